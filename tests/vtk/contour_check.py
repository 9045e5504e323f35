#!/usr/bin/env python3
"""Snapshots read by the VTK library itself, and filtered as ParaView filters them.

sphch writes its snapshots as VTK ImageData (.vti) so that ParaView's Contour, Slice and Clip
filters work on them directly. This check runs two short scenes with the sphch binary given, a
2D disc and a 3D ball of c ≈ 0.9 in c ≈ 0.1 (a tanh profile, read from an initial CSV; the box
is not square and the ball off its centre, so that a swapped or reversed axis shows), and
reads their snapshots with VTK's own vtkXMLImageDataReader, not with the Rust reader:

* the grid is the lattice: dimensions, origin (the first particle) and spacing;
* the arrays are those of the run: `c` at t = 0 equals the initial CSV bitwise, and at the last
  snapshot c's minimum, maximum and mass equal the run's `timeseries.csv` row for that time;
* vtkContourFilter at c = 0.5 gives a closed line (2D) or surface (3D) of the size of the circle
  or sphere of radius R (length 2πR, area 4πR², within a few per cent), centred where the disc
  is (which a wrong origin or spacing would move), and a Clip at c = 0.5 keeps the disc's area
  πR² or the ball's volume 4/3 πR³; in 3D a Slice through the centre cuts a disc of radius R.

Usage: contour_check.py SPHCH_BINARY. Exits non-zero with the reason on the first failure.
Needs the `vtk` wheel (python3 -m pip install vtk). About ten seconds.
"""

import csv
import math
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import vtk
from vtk.util.numpy_support import vtk_to_numpy

SCENE = """\
name = "{name}"

[domain]
particles = {counts}
spacing = {spacing}
boundary = {boundary}

[kernel]
kind = "quintic"
support_radius = 3.1

[model]
free_energy = "regular_solution"
omega = 1.0
kbt = 0.21
kappa = 2.0
mobility = 1.0

[initial]
kind = "file"
path = "{csv}"

[time]
scheme = "auto"
order = 2
adaptive = true
tol = 5e-6
dt_initial = 0.01
t_end = {t_end}

[output]
every = {t_end}
vtk_times = [0.0, {t_end}]
interface_level = 0.5
"""

T_END = 0.1


def fail(message):
    sys.exit(f"contour_check: FAILED: {message}")


def check(condition, message):
    if not condition:
        fail(message)


def close(value, want, rel, what):
    check(
        abs(value - want) <= rel * abs(want),
        f"{what} = {value:.6g}, expected {want:.6g} within {100 * rel:g} %",
    )
    print(f"  {what} = {value:.6g} (expected {want:.6g})")


def run_scene(work, name, counts, spacing, centre, radius, sphch):
    """Write the initial CSV of a tanh ball of `radius` at `centre`, run the scene, and return
    (run directory, the initial field by particle index)."""
    dim = len(counts)
    field = []
    rows = []
    total = math.prod(counts)
    for k in range(total):
        index, rest = [], k
        for n in counts:
            index.append(rest % n)
            rest //= n
        x = [(i + 0.5) * spacing for i in index]
        r = math.dist(x, centre)
        c = 0.5 + 0.4 * math.tanh((radius - r) / (2.0 * spacing))
        field.append(c)
        rows.append([repr(v) for v in x] + [repr(c)])
    path = os.path.join(work, f"{name}.csv")
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["x", "y", "z"][:dim] + ["c"])
        w.writerows(rows)
    scene = os.path.join(work, f"{name}.toml")
    with open(scene, "w") as f:
        f.write(
            SCENE.format(
                name=name,
                counts=list(counts),
                spacing=spacing,
                boundary='["periodic"' + ', "periodic"' * (dim - 1) + "]",
                csv=path,
                t_end=T_END,
            )
        )
    out = os.path.join(work, name)
    r = subprocess.run(
        [sphch, "run", "--quiet", "--out", out, scene], capture_output=True, text=True
    )
    check(r.returncode == 0, f"sphch run {name}: exit {r.returncode}: {r.stderr}")
    return out, field


def collection(out, name):
    """The (time, file) entries of the run's .pvd (plain XML; VTK has no reader for it, ParaView
    does)."""
    root = ET.parse(os.path.join(out, f"{name}.pvd")).getroot()
    entries = [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
    check(len(entries) == 2, f"{name}.pvd lists {len(entries)} snapshots, expected 2")
    for _, file in entries:
        check(file.endswith(".vti"), f"{name}.pvd lists {file}, not a .vti")
    return entries


def read_image(path):
    reader = vtk.vtkXMLImageDataReader()
    check(reader.CanReadFile(path), f"vtkXMLImageDataReader cannot read {path}")
    reader.SetFileName(path)
    reader.Update()
    image = reader.GetOutput()
    check(image.GetNumberOfPoints() > 0, f"{path}: VTK read no points")
    return image


def point_array(image, name, path):
    array = image.GetPointData().GetArray(name)
    check(array is not None, f"{path}: no point array `{name}`")
    check(
        array.GetDataType() == vtk.VTK_DOUBLE,
        f"{path}: `{name}` is {array.GetDataTypeAsString()}, not Float64",
    )
    return vtk_to_numpy(array)


def timeseries_row(out, t):
    with open(os.path.join(out, "timeseries.csv")) as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        if float(row["t"]) == t:
            return row
    fail(f"{out}/timeseries.csv has no row at t = {t}")


def integrate(polydata, key):
    """Length, Area or Volume of a filter's output, by vtkIntegrateAttributes."""
    integ = vtk.vtkIntegrateAttributes()
    integ.SetInputData(polydata)
    integ.Update()
    array = integ.GetOutput().GetCellData().GetArray(key)
    return array.GetValue(0) if array is not None else 0.0


def iso(image, value):
    contour = vtk.vtkContourFilter()
    contour.SetInputData(image)
    contour.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "c")
    contour.SetValue(0, value)
    contour.Update()
    return contour.GetOutput()


def clip(image, value):
    clipper = vtk.vtkClipDataSet()
    clipper.SetInputData(image)
    clipper.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "c")
    clipper.SetValue(value)
    clipper.Update()
    return clipper.GetOutput()


def centroid(polydata):
    points = vtk_to_numpy(polydata.GetPoints().GetData())
    return points.mean(axis=0)


def check_scene(sphch, work, name, counts, spacing, centre, radius):
    """The checks on one scene. The box is not a cube and the ball not at its centre, so that a
    snapshot with its axes swapped or reversed does not pass for the initial field."""
    dim = len(counts)
    print(f"{name}: {' x '.join(map(str, counts))}, spacing {spacing}, R = {radius} at {centre}")
    out, field = run_scene(work, name, counts, spacing, centre, radius, sphch)
    entries = collection(out, name)

    # The grid is the lattice.
    first = os.path.join(out, entries[0][1])
    image = read_image(first)
    dims = list(image.GetDimensions())
    check(dims == list(counts) + [1] * (3 - dim), f"{first}: dimensions {dims}")
    origin = image.GetOrigin()
    want_origin = [0.5 * spacing] * dim + [0.0] * (3 - dim)
    check(
        all(abs(o - w) <= 1e-6 * spacing for o, w in zip(origin, want_origin)),
        f"{first}: origin {origin}, expected {want_origin}",
    )
    check(
        all(abs(s - spacing) <= 1e-6 * spacing for s in image.GetSpacing()),
        f"{first}: spacing {image.GetSpacing()}, expected {spacing}",
    )

    # The arrays are the run's: c at t = 0 is the initial CSV, bitwise; mu is there and finite.
    c0 = point_array(image, "c", first)
    check(len(c0) == len(field), f"{first}: {len(c0)} values of c, {len(field)} particles")
    differ = [k for k in range(len(field)) if c0[k] != float(repr(field[k]))]
    check(not differ, f"{first}: c differs from the initial CSV at {len(differ)} points, first {differ[:3]}")
    mu = point_array(image, "mu", first)
    check(all(math.isfinite(v) for v in mu), f"{first}: mu is not finite everywhere")
    print(f"  t = 0: c equals the initial CSV at all {len(field)} points")

    # The last snapshot against the run's time series (c_min, c_max exactly; mass to rounding).
    t_last, file_last = entries[-1]
    last = os.path.join(out, file_last)
    c = point_array(read_image(last), "c", last)
    row = timeseries_row(out, t_last)
    check(float(row["c_min"]) == c.min(), f"{last}: min c {c.min()!r}, timeseries {row['c_min']}")
    check(float(row["c_max"]) == c.max(), f"{last}: max c {c.max()!r}, timeseries {row['c_max']}")
    mass = math.fsum(c) * spacing**dim
    check(
        abs(mass - float(row["mass"])) <= 1e-12 * abs(mass),
        f"{last}: mass {mass!r}, timeseries {row['mass']}",
    )
    check(c0.tolist() != c.tolist(), f"{last}: c did not change from t = 0")
    print(f"  t = {t_last}: min, max and mass of c equal timeseries.csv")

    # The filters on the known field of t = 0 (the run moves the interface a little).
    # Contour at c = 0.5: a line of length 2πR (2D) or a surface of area 4πR² (3D), centred.
    surface = iso(image, 0.5)
    check(surface.GetNumberOfPoints() > 0, f"{first}: Contour at c = 0.5 is empty")
    if dim == 2:
        check(surface.GetNumberOfLines() > 0, f"{first}: Contour at c = 0.5 has no lines")
        close(integrate(surface, "Length"), 2 * math.pi * radius, 0.01, "contour length")
    else:
        check(surface.GetNumberOfPolys() > 0, f"{first}: Contour at c = 0.5 has no triangles")
        close(integrate(surface, "Area"), 4 * math.pi * radius**2, 0.02, "isosurface area")
    mid = centroid(surface)
    check(
        all(abs(mid[a] - centre[a]) <= 0.01 * spacing for a in range(dim)),
        f"{first}: the contour is centred at {mid.tolist()}, the disc at {centre}",
    )
    print(f"  contour centred at {[round(float(v), 4) for v in mid[:dim]]}")

    # Clip at c = 0.5 keeps the inside: area πR² or volume 4/3 πR³.
    inside = clip(image, 0.5)
    if dim == 2:
        close(integrate(inside, "Area"), math.pi * radius**2, 0.01, "clipped area")
    else:
        close(integrate(inside, "Volume"), 4 / 3 * math.pi * radius**3, 0.02, "clipped volume")
        # Slice through the centre: a disc whose c = 0.5 line has length 2πR.
        plane = vtk.vtkPlane()
        plane.SetOrigin(*centre)
        plane.SetNormal(0.0, 0.0, 1.0)
        cutter = vtk.vtkCutter()
        cutter.SetInputData(image)
        cutter.SetCutFunction(plane)
        cutter.Update()
        section = cutter.GetOutput()
        check(section.GetNumberOfPoints() > 0, f"{first}: Slice through the centre is empty")
        # The grid spans the particles, from the first to the last: (n − 1) spacings an axis.
        span = [(n - 1) * spacing for n in counts]
        close(integrate(section, "Area"), span[0] * span[1], 1e-9, "slice area")
        ring = iso(section, 0.5)
        close(integrate(ring, "Length"), 2 * math.pi * radius, 0.01, "contour length on the slice")


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    sphch = os.path.abspath(sys.argv[1])
    print(f"VTK {vtk.vtkVersion.GetVTKVersion()}, {sphch}")
    with tempfile.TemporaryDirectory() as work:
        check_scene(sphch, work, "disc-2d", (48, 40), 1.0, (18.0, 22.0), 10.0)
        check_scene(sphch, work, "ball-3d", (28, 24, 20), 0.5, (6.5, 5.5, 5.0), 3.25)
    print("contour_check: ok")


if __name__ == "__main__":
    main()
