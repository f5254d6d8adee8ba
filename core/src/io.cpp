#include "dem/io.hpp"

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <iomanip>

namespace dem::io {
namespace {

// One data array of a VTK XML file, stored in the appended section. Its values are
// streamed to the file by `write` (no copy of a snapshot is held in memory); `bytes` is
// how many it writes.
struct DataArray {
  std::string section;  // "PointData", "CellData", "FieldData", "Points", "Verts", "Polys"
  std::string type;     // "Float64", "Int64", "Int32"
  std::string name;
  int components = 1;
  std::uint64_t bytes = 0;
  std::function<void(std::ostream&)> write;
};

template <class T>
void put(std::ostream& out, T value) {
  out.write(reinterpret_cast<const char*>(&value), sizeof(T));
}

// An array of `count` tuples of `components` values of type T, value(k, d) giving each.
template <class T, class Value>
DataArray array_of(std::string section, std::string type, std::string name, int components, std::size_t count,
                   Value value) {
  DataArray a{std::move(section), std::move(type), std::move(name), components,
              std::uint64_t(count) * std::uint64_t(components) * sizeof(T), {}};
  a.write = [count, components, value](std::ostream& out) {
    for (std::size_t k = 0; k < count; ++k)
      for (int d = 0; d < components; ++d) put<T>(out, T(value(k, d)));
  };
  return a;
}

// Writes a PolyData file of `points` points, `verts` vertex cells and `polys` polygon
// cells; arrays are grouped by section in the order given.
Status write_polydata(const std::string& path, std::size_t points, std::size_t verts, std::size_t polys,
                      const std::vector<DataArray>& arrays) {
  static_assert(std::endian::native == std::endian::little || std::endian::native == std::endian::big);
  const char* order = std::endian::native == std::endian::little ? "LittleEndian" : "BigEndian";
  std::ostringstream xml;
  xml << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"" << order
      << "\" header_type=\"UInt64\">\n<PolyData>\n";
  std::uint64_t offset = 0;
  auto section = [&](const std::string& name, const std::string& attrs, bool in_piece) {
    bool any = false;
    for (const DataArray& a : arrays) {
      if (a.section != name) continue;
      if (!any) xml << (in_piece ? "  " : "") << "<" << name << attrs << ">\n";
      any = true;
      xml << (in_piece ? "    " : "  ") << "<DataArray type=\"" << a.type << "\"";
      if (!a.name.empty()) xml << " Name=\"" << a.name << "\"";
      if (a.components != 1) xml << " NumberOfComponents=\"" << a.components << "\"";
      if (name == "FieldData") xml << " NumberOfTuples=\"1\"";
      xml << " format=\"appended\" offset=\"" << offset << "\"/>\n";
      offset += sizeof(std::uint64_t) + a.bytes;
    }
    if (any) xml << (in_piece ? "  " : "") << "</" << name << ">\n";
  };
  section("FieldData", "", false);
  xml << "<Piece NumberOfPoints=\"" << points << "\" NumberOfVerts=\"" << verts
      << "\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"" << polys << "\">\n";
  section("PointData", "", true);
  section("CellData", "", true);
  section("Points", "", true);
  section("Verts", "", true);
  section("Polys", "", true);
  xml << "</Piece>\n</PolyData>\n<AppendedData encoding=\"raw\">\n_";

  return write_file_atomically(path, [&](std::ostream& out) {
    out << xml.str();
    // The appended blocks in the order their offsets were given.
    for (const char* name : {"FieldData", "PointData", "CellData", "Points", "Verts", "Polys"})
      for (const DataArray& a : arrays) {
        if (a.section != name) continue;
        put<std::uint64_t>(out, a.bytes);
        a.write(out);
      }
    out << "\n</AppendedData>\n</VTKFile>\n";
  });
}

DataArray time_value(double time) {
  return array_of<double>("FieldData", "Float64", "TimeValue", 1, 1, [time](std::size_t, int) { return time; });
}

}  // namespace

Status write_particles_vtp(const std::string& path, const Particles& p, double time) {
  std::vector<std::size_t> live;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.inv_mass[i] != 0) live.push_back(i);
  const std::size_t n = live.size();
  const std::size_t* at = live.data();
  std::vector<DataArray> arrays{
      time_value(time),
      array_of<double>("PointData", "Float64", "radius", 1, n, [&](std::size_t k, int) { return p.radius[at[k]]; }),
      array_of<std::int64_t>("PointData", "Int64", "id", 1, n, [&](std::size_t k, int) { return p.id[at[k]]; }),
      array_of<double>("PointData", "Float64", "velocity", 3, n, [&](std::size_t k, int d) { return p.v[at[k]][d]; }),
      array_of<double>("PointData", "Float64", "angular_velocity", 3, n,
                       [&](std::size_t k, int d) { return p.w[at[k]][d]; }),
      array_of<double>("Points", "Float64", "", 3, n, [&](std::size_t k, int d) { return p.x[at[k]][d]; }),
      array_of<std::int64_t>("Verts", "Int64", "connectivity", 1, n, [](std::size_t k, int) { return k; }),
      array_of<std::int64_t>("Verts", "Int64", "offsets", 1, n, [](std::size_t k, int) { return k + 1; })};
  return write_polydata(path, n, n, 0, arrays);
}

Status write_triangles_vtp(const std::string& path, const std::vector<geom::Triangle>& triangles,
                           const std::vector<std::int32_t>& wall, double time) {
  if (wall.size() != triangles.size())
    return invalid_argument("wall", "one wall index per triangle: " + std::to_string(wall.size()) + " for " +
                                        std::to_string(triangles.size()));
  const std::size_t n = triangles.size();
  std::vector<DataArray> arrays{
      time_value(time),
      array_of<std::int32_t>("CellData", "Int32", "wall", 1, n, [&](std::size_t t, int) { return wall[t]; }),
      // Each triangle's three corners, one point each.
      array_of<double>("Points", "Float64", "", 3, 3 * n,
                       [&](std::size_t k, int d) { return triangles[k / 3][k % 3][d]; }),
      array_of<std::int64_t>("Polys", "Int64", "connectivity", 1, 3 * n, [](std::size_t k, int) { return k; }),
      array_of<std::int64_t>("Polys", "Int64", "offsets", 1, n, [](std::size_t t, int) { return 3 * (t + 1); })};
  return write_polydata(path, 3 * n, 0, n, arrays);
}

std::vector<geom::Triangle> wall_body_triangles(const Wall& wall, const geom::SurfaceTiling& tiling) {
  std::vector<geom::Triangle> out;
  std::visit([&](const auto& shape) { shape.append_triangles(tiling, out); }, wall.shape);
  return out;
}

std::vector<geom::Triangle> wall_triangles_at(const std::vector<geom::Triangle>& body, const WallMotion& motion,
                                              double angle) {
  if (angle == 0) return body;
  // The same transform as the contact loop's: world = c + R(angle) (body - c).
  const Mat3 rot = Eigen::AngleAxisd(angle, motion.axis_dir).toRotationMatrix();
  const Vec3& c = motion.axis_point;
  std::vector<geom::Triangle> out(body.size());
  for (std::size_t t = 0; t < body.size(); ++t)
    for (int k = 0; k < 3; ++k) out[t][std::size_t(k)] = c + rot * (body[t][std::size_t(k)] - c);
  return out;
}

Status write_pvd(const std::string& path, const std::vector<PvdEntry>& entries) {
  return write_file_atomically(path, [&](std::ostream& out) {
    out << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n"
        << std::setprecision(17);
    for (const PvdEntry& e : entries)
      out << "  <DataSet timestep=\"" << e.time << "\" group=\"\" part=\"" << e.part << "\" file=\"" << e.file
          << "\"/>\n";
    out << "</Collection>\n</VTKFile>\n";
  });
}

Status write_file_atomically(const std::string& path, const std::function<void(std::ostream&)>& body) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return Error{Error::Code::kIo, "vtk_dir", "cannot write " + tmp};
    body(out);
    if (!out) return Error{Error::Code::kIo, "vtk_dir", "failed writing " + tmp};
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Error{Error::Code::kIo, "vtk_dir", "cannot rename " + tmp + ": " + ec.message()};
  return Status::Ok();
}

Status write_csv(const std::string& path, const std::vector<std::string>& columns,
                 const std::vector<std::vector<double>>& rows) {
  std::ofstream out(path, std::ios::trunc);
  if (!out) return Error{Error::Code::kIo, "path", "cannot write " + path};
  for (std::size_t c = 0; c < columns.size(); ++c) out << (c ? "," : "") << columns[c];
  out << "\n" << std::setprecision(17);
  for (const auto& row : rows) {
    if (row.size() != columns.size())
      return invalid_argument("rows", "a CSV row has " + std::to_string(row.size()) + " values for " +
                                          std::to_string(columns.size()) + " columns");
    for (std::size_t c = 0; c < row.size(); ++c) out << (c ? "," : "") << row[c];
    out << "\n";
  }
  if (!out) return Error{Error::Code::kIo, "path", "failed writing " + path};
  return Status::Ok();
}

}  // namespace dem::io
