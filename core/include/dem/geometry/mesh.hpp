#pragma once
// Rigid triangle-mesh wall, loaded from STL (binary or ASCII), queried through a uniform grid
// of triangle bins built once. Two-sided: distance >= 0, normal towards p's side.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "dem/geometry/surface.hpp"

namespace dem::geom {

enum class StlFormat { kAscii, kBinary };

// Writes triangles as STL. Binary files carry `header` (truncated to 80 bytes, zero padded)
// and 32-bit floats; ASCII files use `header` as the solid name and 17 significant digits, so
// reading back gives the same doubles. `scale` divides coordinates (metres -> file units).
Status write_stl(const std::string& path, const std::vector<Triangle>& triangles, StlFormat format,
                 const std::string& header = "dem", double scale = 1.0);

// Reads the raw triangles of an STL file (no validation beyond the format), coordinates
// multiplied by `scale`. Binary is recognised by its size (84 + 50 n bytes, n from the
// header), whatever its first bytes are; otherwise a file starting with "solid" is parsed as
// ASCII. Errors name the file.
Result<std::vector<Triangle>> read_stl(const std::string& path, double scale = 1.0);

class TriangleMesh {
 public:
  // Validates the triangles: non-finite coordinates are an error; degenerate (zero-area)
  // triangles are skipped and counted; no triangle left is an error. `source` names where
  // the triangles came from in error messages.
  static Result<TriangleMesh> from_triangles(std::vector<Triangle> triangles,
                                             const std::string& source = "triangles");
  // Loads an STL file; `scale` converts file units to metres (e.g. 0.001 for millimetres).
  static Result<TriangleMesh> load_stl(const std::string& path, double scale = 1.0);

  int query(const Vec3& p, double max_distance, SurfacePoint out[kMaxSurfacePoints]) const;
  Aabb bounds() const { return box_; }
  // A mesh is never treated as axisymmetric (checking it would need a tolerance on the
  // tessellation); a turning meshed barrel therefore always triggers neighbour rebuilds.
  bool is_axisymmetric_about(const Vec3&, const Vec3&) const { return false; }

  Status write_stl(const std::string& path, StlFormat format, const std::string& header = "dem") const;

  int triangle_count() const { return static_cast<int>(tris_.size()); }
  int degenerate_skipped() const { return degenerate_skipped_; }
  Triangle triangle(int i) const { return {tris_[i].a, tris_[i].b, tris_[i].c}; }
  std::vector<Triangle> triangles() const;
  void append_triangles(const SurfaceTiling&, std::vector<Triangle>& out) const;
  // Grid resolution (cells along x, y, z), for diagnostics.
  std::array<int, 3> grid_dims() const { return dims_; }

 private:
  struct Tri {
    Vec3 a, b, c;
    Vec3 normal;  // unit
    Vec3 center;    // bounding sphere about the centroid (radius to the farthest vertex):
    double radius;  // a cheap reject before the exact closest-point test
  };
  void build_grid();

  std::vector<Tri> tris_;
  std::vector<std::array<int, 3>> tri_cell_lo_;  // first grid cell each triangle's box touches
  std::vector<std::uint32_t> cell_start_;        // CSR: triangles of cell k are
  std::vector<std::uint32_t> cell_items_;        // cell_items_[cell_start_[k] .. cell_start_[k+1])
  std::array<int, 3> dims_ = {1, 1, 1};
  Vec3 origin_ = Vec3::Zero();
  double cell_ = 1.0;
  double inv_cell_ = 1.0;
  Aabb box_;
  double tol_ = 0;  // closest points closer than this are the same point
  int degenerate_skipped_ = 0;
};

}  // namespace dem::geom
