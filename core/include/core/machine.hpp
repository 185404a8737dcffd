// The machine a result was made on, for provenance sections and speed figures: host name, CPU
// model (/proc/cpuinfo), core count, OS (uname) and the load averages over 1, 5 and 15 minutes
// (getloadavg; a speed figure means little without the load it was measured at), and the CPU
// time of this process.
//
//   nlohmann::json j;
//   j["machine"] = hopper::MachineJson();  // {"hostname", "cpu_model", "cores", "os", "load_average_1_5_15_min"}
#pragma once

#include <nlohmann/json.hpp>

namespace hopper {

// Keys that cannot be read on this system are left out.
nlohmann::json MachineJson();

// CPU time of this process so far, all threads, user + system (getrusage), s: the time a speed
// figure is divided by, far less sensitive to other load on the machine than wall time.
double ProcessCpuSeconds();

}  // namespace hopper
