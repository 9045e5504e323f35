"""Render the c = 0.5 isosurface of a 3D sphch run to PNG with ParaView.

    sphch figures RUN_DIR                                   # writes <name>-isosurface.pvd and .vtp
    xvfb-run -a pvbatch paper/isosurface.py RUN_DIR OUT.png [--all]

Loads RUN_DIR/<name>-isosurface.pvd (the surface `sphch figures` writes for every snapshot),
draws it inside the outline of the periodic box read from RUN_DIR/config.toml,
and saves the last time to OUT.png; with --all, every time to OUT_<k>.png (k the collection's
index). The surface's colour is the height z, so the depth of a bicontinuous pattern reads in a
still picture. Triangles across a periodic seam are drawn just past the box edge (sphch's mesh is
unwrapped there), so the surface may stick out of the box by half a spacing.
"""

import glob
import os
import sys
import tomllib

from paraview.simple import (
    Box,
    Calculator,
    ColorBy,
    CreateView,
    GetColorTransferFunction,
    Outline,
    PVDReader,
    Render,
    SaveScreenshot,
    Show,
)


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    if len(args) != 2:
        sys.exit(__doc__)
    run_dir, out = args
    every = "--all" in argv

    with open(os.path.join(run_dir, "config.toml"), "rb") as f:
        cfg = tomllib.load(f)
    name = cfg["name"]
    counts = cfg["domain"]["particles"]
    spacing = cfg["domain"]["spacing"]
    if len(counts) != 3:
        sys.exit(f"{run_dir}: domain.particles = {counts}: not a 3D run")
    pvd = os.path.join(run_dir, f"{name}-isosurface.pvd")
    if not os.path.exists(pvd):
        found = glob.glob(os.path.join(run_dir, "*-isosurface.pvd"))
        sys.exit(f"{pvd} is missing (found {found}); run `sphch figures {run_dir}` first")

    surface = PVDReader(FileName=pvd)
    times = list(surface.TimestepValues) if surface.TimestepValues else [0.0]
    # The box the particles fill: [0, n·spacing] per axis.
    size = [n * spacing for n in counts]
    box = Box(XLength=size[0], YLength=size[1], ZLength=size[2],
              Center=[s / 2 for s in size])

    view = CreateView("RenderView")
    view.ViewSize = [900, 900]
    view.Background = [1.0, 1.0, 1.0]
    view.OrientationAxesVisibility = 1
    try:  # ParaView 5.10+ separates the palette from the background
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    height = Calculator(Input=surface, ResultArrayName="z", Function="coordsZ")
    shown = Show(height, view)
    ColorBy(shown, ("POINTS", "z"))
    lut = GetColorTransferFunction("z")
    lut.ApplyPreset("Viridis (matplotlib)", True)
    lut.RescaleTransferFunction(0.0, size[2])
    shown.SetScalarBarVisibility(view, False)
    shown.Specular = 0.3
    outline = Show(Outline(Input=box), view)
    outline.DiffuseColor = [0.0, 0.0, 0.0]
    outline.AmbientColor = [0.0, 0.0, 0.0]
    outline.LineWidth = 2.0

    centre = [s / 2 for s in size]
    diag = (size[0] ** 2 + size[1] ** 2 + size[2] ** 2) ** 0.5
    view.CameraFocalPoint = centre
    view.CameraPosition = [centre[0] + 1.6 * diag, centre[1] - 1.2 * diag, centre[2] + 1.0 * diag]
    view.CameraViewUp = [0.0, 0.0, 1.0]
    view.CameraParallelProjection = 0

    frames = list(enumerate(times)) if every else [(len(times) - 1, times[-1])]
    stem, ext = os.path.splitext(out)
    for k, t in frames:
        view.ViewTime = t
        Render(view)
        path = f"{stem}_{k:04d}{ext or '.png'}" if every else out
        SaveScreenshot(path, view, ImageResolution=[900, 900])
        print(f"{path}: t = {t}")


if __name__ == "__main__":
    main(sys.argv[1:])
