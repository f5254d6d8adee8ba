#include "dem/io.hpp"

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <iomanip>

namespace dem::io {
namespace {

// One data array of a VTK XML file, stored in the appended section.
struct DataArray {
  std::string section;  // "PointData", "CellData", "FieldData", "Points", "Verts", "Polys"
  std::string type;     // "Float64", "Int64", "Int32"
  std::string name;
  int components = 1;
  std::vector<char> bytes;
};

template <class T>
void append(std::vector<char>& bytes, T value) {
  const char* b = reinterpret_cast<const char*>(&value);
  bytes.insert(bytes.end(), b, b + sizeof(T));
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
      offset += sizeof(std::uint64_t) + a.bytes.size();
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
        const std::uint64_t n = a.bytes.size();
        out.write(reinterpret_cast<const char*>(&n), sizeof n);
        out.write(a.bytes.data(), std::streamsize(a.bytes.size()));
      }
    out << "\n</AppendedData>\n</VTKFile>\n";
  });
}

DataArray time_value(double time) {
  DataArray a{"FieldData", "Float64", "TimeValue", 1, {}};
  append(a.bytes, time);
  return a;
}

}  // namespace

Status write_particles_vtp(const std::string& path, const Particles& p, double time) {
  std::vector<std::size_t> live;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.inv_mass[i] != 0) live.push_back(i);
  std::vector<DataArray> arrays{time_value(time),
                                {"PointData", "Float64", "radius", 1, {}},
                                {"PointData", "Int64", "id", 1, {}},
                                {"PointData", "Float64", "velocity", 3, {}},
                                {"PointData", "Float64", "angular_velocity", 3, {}},
                                {"Points", "Float64", "", 3, {}},
                                {"Verts", "Int64", "connectivity", 1, {}},
                                {"Verts", "Int64", "offsets", 1, {}}};
  std::int64_t k = 0;
  for (std::size_t i : live) {
    append(arrays[1].bytes, p.radius[i]);
    append(arrays[2].bytes, std::int64_t(p.id[i]));
    for (int d = 0; d < 3; ++d) append(arrays[3].bytes, p.v[i][d]);
    for (int d = 0; d < 3; ++d) append(arrays[4].bytes, p.w[i][d]);
    for (int d = 0; d < 3; ++d) append(arrays[5].bytes, p.x[i][d]);
    append(arrays[6].bytes, k);
    append(arrays[7].bytes, ++k);
  }
  return write_polydata(path, live.size(), live.size(), 0, arrays);
}

Status write_triangles_vtp(const std::string& path, const std::vector<geom::Triangle>& triangles,
                           const std::vector<std::int32_t>& wall, double time) {
  if (wall.size() != triangles.size())
    return invalid_argument("wall", "one wall index per triangle: " + std::to_string(wall.size()) + " for " +
                                        std::to_string(triangles.size()));
  std::vector<DataArray> arrays{time_value(time),
                                {"CellData", "Int32", "wall", 1, {}},
                                {"Points", "Float64", "", 3, {}},
                                {"Polys", "Int64", "connectivity", 1, {}},
                                {"Polys", "Int64", "offsets", 1, {}}};
  std::int64_t k = 0;
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    append(arrays[1].bytes, wall[t]);
    for (const Vec3& v : triangles[t]) {
      for (int d = 0; d < 3; ++d) append(arrays[2].bytes, v[d]);
      append(arrays[3].bytes, k++);
    }
    append(arrays[4].bytes, k);
  }
  return write_polydata(path, 3 * triangles.size(), 0, triangles.size(), arrays);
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
