// H5MD trajectory writer and its XDMF side file; layout in sim/include/sim/scene/h5md_writer.hpp,
// its paths and units defined once in core/h5md.hpp (shared with the readers).
// core/h5.hpp has no integer-array or string-array attributes (H5MD needs version = [1, 1] and
// boundary = ["none", "none"]), so the two small helpers below use the HDF5 C API directly.
#include "sim/scene/h5md_writer.hpp"

#include <fmt/format.h>

#include "core/error.hpp"
#include "core/h5md.hpp"

namespace hopper::sim {
namespace {

void SetIntArrayAttribute(hid_t file, const std::string& object, const std::string& name, const std::vector<int>& values) {
  const hid_t obj = H5Oopen(file, object.c_str(), H5P_DEFAULT);
  const hsize_t dims[1] = {values.size()};
  const hid_t space = H5Screate_simple(1, dims, nullptr);
  const hid_t attr = H5Acreate2(obj, name.c_str(), H5T_STD_I32LE, space, H5P_DEFAULT, H5P_DEFAULT);
  const herr_t status = attr >= 0 ? H5Awrite(attr, H5T_NATIVE_INT, values.data()) : -1;
  if (attr >= 0) H5Aclose(attr);
  H5Sclose(space);
  if (obj >= 0) H5Oclose(obj);
  if (obj < 0 || status < 0) throw InputError(fmt::format("cannot write attribute {} on {}", name, object));
}

void SetStringArrayAttribute(hid_t file, const std::string& object, const std::string& name,
                             const std::vector<std::string>& values) {
  std::size_t width = 1;
  for (const auto& v : values) width = std::max(width, v.size() + 1);
  std::vector<char> data(width * values.size(), '\0');
  for (std::size_t i = 0; i < values.size(); ++i) values[i].copy(&data[i * width], values[i].size());
  const hid_t obj = H5Oopen(file, object.c_str(), H5P_DEFAULT);
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, width);
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  const hsize_t dims[1] = {values.size()};
  const hid_t space = H5Screate_simple(1, dims, nullptr);
  const hid_t attr = H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
  const herr_t status = attr >= 0 ? H5Awrite(attr, type, data.data()) : -1;
  if (attr >= 0) H5Aclose(attr);
  H5Sclose(space);
  H5Tclose(type);
  if (obj >= 0) H5Oclose(obj);
  if (obj < 0 || status < 0) throw InputError(fmt::format("cannot write attribute {} on {}", name, object));
}

}  // namespace

H5mdWriter::H5mdWriter(const std::string& write_path, const std::string& final_name, const Provenance& provenance,
                       const std::vector<double>& radius_m, const std::vector<double>& box_edges_m)
    : n_(radius_m.size()), final_name_(final_name) {
  HOPPER_CHECK(box_edges_m.size() == 2) << "2D box";
  file_ = std::make_unique<H5File>(H5File::Create(write_path));
  const hid_t f = file_->id();
  WriteProvenance(f, provenance);
  H5EnsureGroup(f, h5md::kAuthor);
  H5EnsureGroup(f, h5md::kCreator);
  SetIntArrayAttribute(f, h5md::kRoot, "version", {1, 1});
  H5SetAttribute(f, h5md::kAuthor, "name", std::string("hopperflow user"));
  H5SetAttribute(f, h5md::kCreator, "name", std::string("hopperflow"));
  H5SetAttribute(f, h5md::kCreator, "version", std::string(provenance.version));
  H5EnsureGroup(f, h5md::kBox);
  H5SetAttribute(f, h5md::kBox, "dimension", std::int64_t{2});
  SetStringArrayAttribute(f, h5md::kBox, "boundary", {"none", "none"});
  H5WriteDoubles(f, h5md::kBoxEdges, box_edges_m, {2}, h5md::kLengthUnit);
  H5WriteDoubles(f, h5md::kRadius, radius_m, {n_}, h5md::kLengthUnit);
  std::vector<std::int64_t> species(n_, 0), ids(n_);
  for (std::size_t i = 0; i < n_; ++i) ids[i] = static_cast<std::int64_t>(i);
  H5WriteInts(f, h5md::kSpecies, species, {n_});
  H5WriteInts(f, h5md::kId, ids, {n_});
  H5EnsureGroup(f, h5md::kPosition);
  H5EnsureGroup(f, h5md::kVelocity);
  pos_step_ = std::make_unique<H5Appendable>(f, h5md::kPositionStep, std::vector<hsize_t>{}, "", true);
  pos_time_ = std::make_unique<H5Appendable>(f, h5md::kPositionTime, std::vector<hsize_t>{}, h5md::kTimeUnit);
  pos_value_ = std::make_unique<H5Appendable>(f, h5md::kPositionValue, std::vector<hsize_t>{n_, 2}, h5md::kLengthUnit, false, 1);
  vel_step_ = std::make_unique<H5Appendable>(f, h5md::kVelocityStep, std::vector<hsize_t>{}, "", true);
  vel_time_ = std::make_unique<H5Appendable>(f, h5md::kVelocityTime, std::vector<hsize_t>{}, h5md::kTimeUnit);
  vel_value_ = std::make_unique<H5Appendable>(f, h5md::kVelocityValue, std::vector<hsize_t>{n_, 2}, h5md::kVelocityUnit, false, 1);
  buffer_.resize(2 * n_);
}

H5mdWriter::~H5mdWriter() = default;

void H5mdWriter::WriteFrame(std::int64_t step, double time_s, const std::vector<double>& x_m, const std::vector<double>& y_m,
                            const std::vector<double>& vx_m_s, const std::vector<double>& vy_m_s) {
  HOPPER_CHECK(file_) << "WriteFrame after Close";
  HOPPER_CHECK(x_m.size() == n_ && y_m.size() == n_ && vx_m_s.size() == n_ && vy_m_s.size() == n_);
  HOPPER_CHECK(!spin_value_ || spin_written_) << "every frame of a trajectory has the spins, or none";
  spin_written_ = false;
  pos_step_->Append(&step);
  pos_time_->Append(&time_s);
  for (std::size_t i = 0; i < n_; ++i) buffer_[2 * i] = x_m[i], buffer_[2 * i + 1] = y_m[i];
  pos_value_->Append(buffer_.data());
  vel_step_->Append(&step);
  vel_time_->Append(&time_s);
  for (std::size_t i = 0; i < n_; ++i) buffer_[2 * i] = vx_m_s[i], buffer_[2 * i + 1] = vy_m_s[i];
  vel_value_->Append(buffer_.data());
  times_.push_back(time_s);
}

void H5mdWriter::WriteFrame(std::int64_t step, double time_s, const std::vector<double>& x_m, const std::vector<double>& y_m,
                            const std::vector<double>& vx_m_s, const std::vector<double>& vy_m_s,
                            const std::vector<double>& omega_rad_s) {
  HOPPER_CHECK(file_) << "WriteFrame after Close";
  HOPPER_CHECK(omega_rad_s.size() == n_);
  if (!spin_value_) {
    HOPPER_CHECK(times_.empty()) << "every frame of a trajectory has the spins, or none";
    const hid_t f = file_->id();
    H5EnsureGroup(f, h5md::kSpin);
    spin_step_ = std::make_unique<H5Appendable>(f, h5md::kSpinStep, std::vector<hsize_t>{}, "", true);
    spin_time_ = std::make_unique<H5Appendable>(f, h5md::kSpinTime, std::vector<hsize_t>{}, h5md::kTimeUnit);
    spin_value_ = std::make_unique<H5Appendable>(f, h5md::kSpinValue, std::vector<hsize_t>{n_}, h5md::kSpinUnit,
                                                 false, 1);
  }
  spin_step_->Append(&step);
  spin_time_->Append(&time_s);
  spin_value_->Append(omega_rad_s.data());
  const std::size_t frames_before = times_.size();
  spin_written_ = true;
  WriteFrame(step, time_s, x_m, y_m, vx_m_s, vy_m_s);
  HOPPER_CHECK(times_.size() == frames_before + 1);
}

void H5mdWriter::Close() {
  pos_step_.reset(), pos_time_.reset(), pos_value_.reset();
  vel_step_.reset(), vel_time_.reset(), vel_value_.reset();
  spin_step_.reset(), spin_time_.reset(), spin_value_.reset();
  if (file_) file_->Close();
  file_.reset();
}

std::string H5mdWriter::XdmfText() const {
  const std::size_t t = times_.size();
  std::string x =
      "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
      "<!-- hopperflow trajectory: points of the H5MD file " + final_name_ + " -->\n"
      "<Xdmf Version=\"3.0\">\n <Domain>\n  <Grid Name=\"trajectory\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  const auto slab = [&](std::size_t frame, const char* dataset, int first_component, int components) {
    return fmt::format(
        "     <DataItem ItemType=\"HyperSlab\" Dimensions=\"{n} {c}\" Format=\"XML\">\n"
        "      <DataItem Dimensions=\"3 3\" Format=\"XML\">{f} 0 {fc} 1 1 1 1 {n} {c}</DataItem>\n"
        "      <DataItem Dimensions=\"{t} {n} 2\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{file}:{ds}</DataItem>\n"
        "     </DataItem>\n",
        fmt::arg("n", n_), fmt::arg("c", components), fmt::arg("f", frame), fmt::arg("fc", first_component), fmt::arg("t", t),
        fmt::arg("file", final_name_), fmt::arg("ds", dataset));
  };
  for (std::size_t k = 0; k < t; ++k) {
    x += fmt::format("   <Grid Name=\"frame{}\" GridType=\"Uniform\">\n    <Time Value=\"{:.9g}\"/>\n", k, times_[k]);
    x += fmt::format("    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{}\"/>\n", n_);
    x += "    <Geometry GeometryType=\"XY\">\n" + slab(k, h5md::kPositionValue, 0, 2) + "    </Geometry>\n";
    x += "    <Attribute Name=\"vx_m_s\" AttributeType=\"Scalar\" Center=\"Node\">\n" +
         slab(k, h5md::kVelocityValue, 0, 1) + "    </Attribute>\n";
    x += "    <Attribute Name=\"vy_m_s\" AttributeType=\"Scalar\" Center=\"Node\">\n" +
         slab(k, h5md::kVelocityValue, 1, 1) + "    </Attribute>\n";
    x += fmt::format(
        "    <Attribute Name=\"radius_m\" AttributeType=\"Scalar\" Center=\"Node\">\n"
        "     <DataItem Dimensions=\"{}\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">{}:{}</DataItem>\n"
        "    </Attribute>\n   </Grid>\n",
        n_, final_name_, h5md::kRadius);
  }
  x += "  </Grid>\n </Domain>\n</Xdmf>\n";
  return x;
}

}  // namespace hopper::sim
