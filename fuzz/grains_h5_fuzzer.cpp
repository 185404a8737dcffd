// libFuzzer harness: the H5MD grains reader of kind = "grains" scenes (scene.grains_file).
// Structure-aware: the input bytes choose which datasets exist, their shapes (consistent or
// not), their unit attributes (right, alternative spellings or wrong) and their values (raw
// doubles: NaN, infinities and denormals included), and the frame asked for. The file is then
// written with real HDF5 and read through sim::ParseScene, so the fuzzer exercises our
// validation of a well-formed HDF5 file, not HDF5's own parser.
#include <algorithm>
#include <cstring>
#include <vector>

#include "core/h5.hpp"
#include "fuzz_common.hpp"
#include "sim/scene/scene.hpp"

namespace {

class Bytes {
 public:
  Bytes(const std::uint8_t* d, std::size_t n) : d_(d), n_(n) {}
  std::uint8_t Byte() { return i_ < n_ ? d_[i_++] : 0; }
  double Double() {
    double v = 0.0;
    if (i_ + sizeof v <= n_) {
      std::memcpy(&v, d_ + i_, sizeof v);
      i_ += sizeof v;
    } else {
      v = 1e-3 * Byte();  // past the end: small finite values
    }
    return v;
  }

 private:
  const std::uint8_t* d_;
  std::size_t n_, i_ = 0;
};

const char* Unit(std::uint8_t b, const char* right, const char* alternative) {
  switch (b % 5) {
    case 0: return right;
    case 1: return alternative;
    case 2: return "mm";
    case 3: return "";  // no unit attribute
    default: return right;
  }
}

void Dataset(hid_t f, const std::string& path, Bytes& in, std::vector<hsize_t> dims, const char* unit) {
  if (in.Byte() % 7 == 0 && !dims.empty()) dims.back() += 1;  // a shape that does not match
  hsize_t n = 1;
  for (hsize_t d : dims) n *= d;
  std::vector<double> v(n);
  for (double& x : v) x = in.Double();
  hopper::H5WriteDoubles(f, path, v, dims, unit);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace hopper;
  fuzz::Silence();
  Bytes in(data, size);
  const std::uint8_t flags = in.Byte();
  const hsize_t frames = 1 + in.Byte() % 3, n = 1 + in.Byte() % 24;
  const int frame = static_cast<int>(in.Byte() % 8) - 4;
  static const std::string path = fuzz::ScratchPath("grains.h5");
  {
    H5File file = H5File::Create(path);
    const hid_t f = file.id();
    if (!(flags & 1)) Dataset(f, "/particles/all/position/value", in, {frames, n, 2}, Unit(in.Byte(), "m", "m"));
    if (flags & 2) Dataset(f, "/particles/all/velocity/value", in, {frames, n, 2}, Unit(in.Byte(), "m s-1", "m/s"));
    if (flags & 4) Dataset(f, "/particles/all/angular_velocity/value", in, {frames, n}, Unit(in.Byte(), "rad s-1", "rad/s"));
    if (flags & 8) Dataset(f, "/particles/all/radius", in, {n}, Unit(in.Byte(), "m", "m"));
  }
  const std::string scene = "[scene]\nkind = \"grains\"\ngrains_file = \"" + path + "\"\ngrains_frame = " +
                            std::to_string(frame) + "\n[time]\nduration_s = 0.001\n";
  fuzz::Expect([&] { sim::ParseScene(scene, "fuzz_grains_scene.toml"); });
  return 0;
}
