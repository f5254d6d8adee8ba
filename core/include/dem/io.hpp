#pragma once
// Output: snapshots as VTK XML PolyData (.vtp; ParaView reads them directly: glyph the
// particles by "radius" to see spheres), a ParaView collection (.pvd) that makes them a
// time series, and time series as CSV.
#include <cstdint>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "dem/geometry/surface.hpp"
#include "dem/particles.hpp"
#include "dem/walls.hpp"

namespace dem::io {

// Live particles (inv_mass > 0) as points with point data radius, id, velocity and
// angular_velocity, and field data TimeValue. Raw appended binary, little-endian. Written
// to PATH.tmp and renamed: a reader never sees half a file.
Status write_particles_vtp(const std::string& path, const Particles& p, double time);

// Triangles as polygons with cell data `wall` (the index of the wall each belongs to).
Status write_triangles_vtp(const std::string& path, const std::vector<geom::Triangle>& triangles,
                           const std::vector<std::int32_t>& wall, double time);

// A wall's triangles (body frame, SurfaceTiling) carried to the world frame at `angle`
// (radians turned about the wall's motion axis).
std::vector<geom::Triangle> wall_triangles_at(const std::vector<geom::Triangle>& body, const WallMotion& motion,
                                              double angle);
// A wall's own triangles in its body frame.
std::vector<geom::Triangle> wall_body_triangles(const Wall& wall, const geom::SurfaceTiling& tiling);

// A ParaView collection: each entry a file (relative to the .pvd) at a time, as part
// `part` of that time step.
struct PvdEntry {
  double time = 0;
  int part = 0;
  std::string file;
};
Status write_pvd(const std::string& path, const std::vector<PvdEntry>& entries);

// Writes `body` to PATH.tmp and renames it to PATH: a reader sees the old file or the
// whole new one, never half of it. Errors name the field vtk_dir.
Status write_file_atomically(const std::string& path, const std::function<void(std::ostream&)>& body);

// A CSV file with a header row; each row has columns.size() values.
Status write_csv(const std::string& path, const std::vector<std::string>& columns,
                 const std::vector<std::vector<double>>& rows);

}  // namespace dem::io
