"""Reads a snapshot series (snapshots.pvd) with VTK's own XML reader and checks it:
every file opens, the particles carry radius, id, velocity and angular_velocity, the
fixed walls are there, and the screw (the turning wall) is at a different angle in the
last snapshot than in the first. Prints what it read; exits non-zero on a failed check."""
import math
import os
import sys
import xml.etree.ElementTree as ET

from vtkmodules.vtkIOXML import vtkXMLPolyDataReader


def read(path):
    r = vtkXMLPolyDataReader()
    r.SetFileName(path)
    r.Update()
    if r.GetErrorCode() != 0:
        sys.exit(f"FAIL: VTK could not read {path}")
    return r.GetOutput()


def main(pvd):
    folder = os.path.dirname(pvd)
    entries = [(float(d.get("timestep")), int(d.get("part")), d.get("file"))
               for d in ET.parse(pvd).getroot().iter("DataSet")]
    times = sorted({t for t, _, _ in entries})
    if len(times) < 3:
        sys.exit(f"FAIL: {len(times)} time steps in {pvd}")
    by_part = {p: [(t, f) for t, q, f in entries if q == p] for p in (0, 1, 2)}
    for t, f in by_part[0]:
        out = read(os.path.join(folder, f))
        n = out.GetNumberOfPoints()
        data = out.GetPointData()
        for name in ("radius", "id", "velocity", "angular_velocity"):
            a = data.GetArray(name)
            if a is None or a.GetNumberOfTuples() != n:
                sys.exit(f"FAIL: {f} has no array {name} of {n} values")
        if out.GetNumberOfVerts() != n:
            sys.exit(f"FAIL: {f}: {out.GetNumberOfVerts()} vertex cells for {n} points")
        if n > 0:
            r = data.GetArray("radius").GetRange()
            if not (0 < r[0] <= r[1] < 0.01):
                sys.exit(f"FAIL: {f}: radius range {r}")
    last = read(os.path.join(folder, by_part[0][-1][1]))
    if last.GetNumberOfPoints() < 100:
        sys.exit(f"FAIL: the last snapshot holds {last.GetNumberOfPoints()} particles")
    fixed = read(os.path.join(folder, by_part[1][0][1]))
    if fixed.GetNumberOfPolys() < 100:
        sys.exit(f"FAIL: the fixed walls have {fixed.GetNumberOfPolys()} triangles")
    first_screw = read(os.path.join(folder, by_part[2][0][1]))
    last_screw = read(os.path.join(folder, by_part[2][-1][1]))
    n = first_screw.GetNumberOfPoints()
    if n == 0 or n != last_screw.GetNumberOfPoints():
        sys.exit(f"FAIL: the screw has {n} and {last_screw.GetNumberOfPoints()} points")
    # The screw turns about the barrel's axis (x): the angle of one vertex about it moved.
    p0 = first_screw.GetPoint(n // 2)
    p1 = last_screw.GetPoint(n // 2)
    turned = math.atan2(p1[2], p1[1]) - math.atan2(p0[2], p0[1])
    if abs(p1[0] - p0[0]) > 1e-12 or abs(math.hypot(p1[1], p1[2]) - math.hypot(p0[1], p0[2])) > 1e-9:
        sys.exit("FAIL: a screw vertex moved other than by a turn about x")
    if abs(math.sin(turned)) < 1e-3 and abs(math.cos(turned) - 1) < 1e-6:
        sys.exit("FAIL: the screw did not turn between the first and the last snapshot")
    print(f"PASS: {len(times)} snapshots, t = {times[0]:.3g} .. {times[-1]:.3g} s; "
          f"{last.GetNumberOfPoints()} particles in the last; fixed walls {fixed.GetNumberOfPolys()} "
          f"triangles; screw {first_screw.GetNumberOfPolys()} triangles, turned between first and last")


if __name__ == "__main__":
    main(sys.argv[1])
