// trace.h5: the trace as HDF5 (Debian's libhdf5, serial), for long runs and for MATLAB, Python
// (h5py) and Julia, which read it directly. Built when CMake finds HDF5 (BSTUNE_HAVE_HDF5).
#include <algorithm>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bstune/io/atomic_file.h"
#include "bstune/io/trace_io.h"
#include "bstune/version.h"

#if BSTUNE_HAVE_HDF5
#include <hdf5.h>
#endif

namespace bstune {

namespace {

// Units of the lateral-error scenarios' columns (the model (83) and the truth vehicle): the
// states and errors e₁ … e₄ [m, m/s, rad, rad/s], F_bs [N], d₁ and d₂ in ė₂ and ė₄ [m/s², rad/s²],
// the surfaces of r = 2 (s₁ in e₂'s unit, s₂d, s₂ and z₂ in ė₂'s), the camera's polynomial and
// the vehicle's own states.
constexpr std::pair<std::string_view, std::string_view> kLateralUnits[] = {
    {"x1", "m"},
    {"x2", "m/s"},
    {"x3", "rad"},
    {"x4", "rad/s"},
    {"y_d", "m"},
    {"e1", "m"},
    {"e2", "m/s"},
    {"e0", "m s"},
    {"u", "N"},
    {"u_applied", "N"},
    {"d1", "m/s^2"},
    {"d1_hat", "m/s^2"},
    {"d2", "rad/s^2"},
    {"d2_hat", "rad/s^2"},
    {"s1", "m/s"},
    {"s2", "m/s^2"},
    {"s2d", "m/s^2"},
    {"z2", "m/s^2"},
    {"s2d_dot", "m/s^3"},
    {"delta", "rad"},
    {"psi_dot_des", "rad/s"},
    {"steering_wheel", "rad"},
    {"c0", "m"},
    {"c1", "rad"},
    {"c2", "1/m"},
    {"c3", "1/m^2"},
    {"yaw_rate", "rad/s"},
    {"ay", "m/s^2"},
    {"kappa", "1/m"},
    {"X", "m"},
    {"Y", "m"},
    {"psi", "rad"},
    {"vx", "m/s"},
    {"vy", "m/s"},
    {"r", "rad/s"},
    {"omega_fl", "rad/s"},
    {"omega_fr", "rad/s"},
    {"omega_rl", "rad/s"},
    {"omega_rr", "rad/s"},
    {"Tb_fl", "N m"},
    {"Tb_fr", "N m"},
    {"Tb_rl", "N m"},
    {"Tb_rr", "N m"},
    {"ax_f", "m/s^2"},
    {"ay_f", "m/s^2"},
    {"s", "m"},
    {"e_y", "m"},
    {"e_psi", "rad"},
};

}  // namespace

std::string TraceColumnUnit(std::string_view column, TraceUnits units) {
  if (column == "t") return "s";
  if (units != TraceUnits::kLateral) return "";
  auto find = [](std::string_view name) -> std::string_view {
    for (const auto& [key, unit] : kLateralUnits) {
      if (key == name) return unit;
    }
    return {};
  };
  std::string_view unit = find(column);
  // A measured column (x1_meas, vx_meas, …) has its quantity's unit.
  constexpr std::string_view kMeas = "_meas";
  if (unit.empty() && column.ends_with(kMeas)) unit = find(column.substr(0, column.size() - 5));
  return std::string(unit);
}

std::string Hdf5DatasetName(std::string_view column) {
  // HDF5 reads '/' as a path separator and '.' alone as the group itself.
  std::string out;
  for (char ch : column) {
    if (ch == '%') {
      out += "%25";
    } else if (ch == '/') {
      out += "%2F";
    } else {
      out += ch;
    }
  }
  if (out.empty()) return "%00";
  if (out == ".") return "%2E";
  return out;
}

bool TraceHdf5Available() { return BSTUNE_HAVE_HDF5 != 0; }

#if BSTUNE_HAVE_HDF5

namespace {

// An HDF5 identifier closed with its own function when it goes out of scope.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }
  /// Closes it now (a file's last metadata is written here): the close function's result.
  herr_t Close() {
    const herr_t result = id_ >= 0 ? close_(id_) : 0;
    id_ = -1;
    return result;
  }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

[[noreturn]] void Fail(const std::filesystem::path& path, const std::string& what) {
  throw std::runtime_error(path.string() + ": HDF5: " + what);
}

// A fixed-length, NUL-terminated string attribute (what MATLAB's h5readatt and h5py read as a
// plain string).
void StringAttribute(const std::filesystem::path& path, hid_t object, const char* name,
                     const std::string& value) {
  const Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  if (!type.ok() || H5Tset_size(type.get(), value.size() + 1) < 0 ||
      H5Tset_strpad(type.get(), H5T_STR_NULLTERM) < 0) {
    Fail(path, std::string("string type for attribute ") + name);
  }
  const Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  const Handle attr(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                    H5Aclose);
  if (!attr.ok() || H5Awrite(attr.get(), type.get(), value.c_str()) < 0) {
    Fail(path, std::string("attribute ") + name);
  }
}

}  // namespace

void WriteTraceHdf5(const std::filesystem::path& path, const Trace& trace,
                    const TraceHdf5Info& info) {
  // Written by HDF5 into the temporary beside the target, then renamed into place: a failed or
  // killed write leaves the target as it was. HDF5's default driver writes each column with one
  // write(2), so the trace is not copied into an image in memory first (that copy's page faults
  // were a third of the process's time).
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors are reported by the returns
  AtomicFileWriter writer(path);
  const size_t rows = static_cast<size_t>(trace.rows());
  {
    Handle file(H5Fcreate(writer.temporary().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                H5Fclose);
    if (!file.ok()) Fail(path, "create");
    StringAttribute(path, file.get(), "creator", std::string("bstune ") + kVersion);
    StringAttribute(path, file.get(), "scenario", info.scenario);
    // The columns in the CSV's order (HDF5 lists datasets by name), one line each.
    std::string order;
    for (const std::string& c : trace.columns()) order += c + "\n";
    StringAttribute(path, file.get(), "columns", order);
    const hsize_t dims[1] = {static_cast<hsize_t>(rows)};
    const Handle space(H5Screate_simple(1, dims, nullptr), H5Sclose);
    if (!space.ok()) Fail(path, "dataspace");
    // No modification times in the object headers: the same trace gives the same bytes.
    const Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    if (!dcpl.ok() || H5Pset_obj_track_times(dcpl.get(), false) < 0) Fail(path, "dataset options");
    std::vector<double> column(rows);
    for (int c = 0; c < trace.cols(); ++c) {
      const std::string& name = trace.columns()[static_cast<size_t>(c)];
      for (size_t i = 0; i < rows; ++i) column[i] = trace(static_cast<int>(i), c);
      const Handle set(H5Dcreate2(file.get(), Hdf5DatasetName(name).c_str(), H5T_IEEE_F64LE,
                                  space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
                       H5Dclose);
      if (!set.ok() || H5Dwrite(set.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT,
                                column.data()) < 0) {
        Fail(path, "column " + name);
      }
      StringAttribute(path, set.get(), "units", TraceColumnUnit(name, info.units));
    }
    if (file.Close() < 0) Fail(path, "close");
  }
  writer.Commit();
}

#else

void WriteTraceHdf5(const std::filesystem::path& path, const Trace&, const TraceHdf5Info&) {
  throw std::runtime_error(path.string() +
                           ": this bstune was built without HDF5 (apt-get install libhdf5-dev, "
                           "then configure again)");
}

#endif

}  // namespace bstune
