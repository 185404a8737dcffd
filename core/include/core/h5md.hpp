// The H5MD trajectory layout of the project (de Buyl, Colberg & Höfling 2014, Comput. Phys.
// Commun. 185, 1546; https://www.nongnu.org/h5md/h5md.html), defined once: the paths the writer
// (sim/scene/h5md_writer.hpp, `hopper sim`) creates and the readers (the scene's grains_file,
// `hopper synth video --trajectory`) open, the units written, the unit spellings a reader
// accepts, and the one unit check every reader applies. docs/formats.md lists the layout.
//
//   /particles/all/position/{step (t) int, time (t) s, value (t, N, 2) m}
//   /particles/all/velocity/{step, time, value (t, N, 2) m s-1}
//   /particles/all/angular_velocity/{step, time, value (t, N) rad s-1}   (optional)
//   /particles/all/radius (N) m, /particles/all/species (N), /particles/all/id (N)
//   /particles/all/box/edges (2) m, /h5md (version), /h5md/author, /h5md/creator
//
//   hopper::h5md::CheckUnit(f.id(), path, hopper::h5md::kPositionValue, hopper::h5md::kLengthUnits);
//   // InputError: run.h5: dataset /particles/all/position/value has unit = "mm"; expected "m" (SI)
#pragma once

#include <hdf5.h>

#include <string>
#include <vector>

namespace hopper::h5md {

inline constexpr const char* kRoot = "/h5md";
inline constexpr const char* kAuthor = "/h5md/author";
inline constexpr const char* kCreator = "/h5md/creator";
inline constexpr const char* kBox = "/particles/all/box";
inline constexpr const char* kBoxEdges = "/particles/all/box/edges";
inline constexpr const char* kRadius = "/particles/all/radius";
inline constexpr const char* kSpecies = "/particles/all/species";
inline constexpr const char* kId = "/particles/all/id";
inline constexpr const char* kPosition = "/particles/all/position";
inline constexpr const char* kPositionStep = "/particles/all/position/step";
inline constexpr const char* kPositionTime = "/particles/all/position/time";
inline constexpr const char* kPositionValue = "/particles/all/position/value";
inline constexpr const char* kVelocity = "/particles/all/velocity";
inline constexpr const char* kVelocityStep = "/particles/all/velocity/step";
inline constexpr const char* kVelocityTime = "/particles/all/velocity/time";
inline constexpr const char* kVelocityValue = "/particles/all/velocity/value";
inline constexpr const char* kSpin = "/particles/all/angular_velocity";
inline constexpr const char* kSpinStep = "/particles/all/angular_velocity/step";
inline constexpr const char* kSpinTime = "/particles/all/angular_velocity/time";
inline constexpr const char* kSpinValue = "/particles/all/angular_velocity/value";

// Units written (the `unit` attribute of each dataset).
inline constexpr const char* kLengthUnit = "m";
inline constexpr const char* kTimeUnit = "s";
inline constexpr const char* kVelocityUnit = "m s-1";
inline constexpr const char* kSpinUnit = "rad s-1";

// Spellings a reader accepts (the written one first).
inline const std::vector<std::string> kLengthUnits = {"m"};
inline const std::vector<std::string> kTimeUnits = {"s"};
inline const std::vector<std::string> kVelocityUnits = {"m s-1", "m/s"};
inline const std::vector<std::string> kSpinUnits = {"rad s-1", "rad/s", "s-1", "1/s"};

// The `unit` attribute of `dataset` is one of `accepted`; else InputError naming the file
// (`path`), the dataset, the unit found (or its absence) and the units expected.
void CheckUnit(hid_t file, const std::string& path, const std::string& dataset, const std::vector<std::string>& accepted);

}  // namespace hopper::h5md
