"""ParaView (pvpython / pvbatch) screenshot of a chutefem run: f (binary scenes) or u (flow).

    pvpython postprocess/paraview_screenshot.py runs/<name>/fem [--out shot.png] [--field f|u]
                                                [--yscale S] [--size 1600 500]
    xvfb-run -a -s "-screen 0 1920x1080x24" pvpython postprocess/paraview_screenshot.py ...
        (no display: Debian's ParaView 5.11 has neither EGL nor OSMesa; it aborts in
        vtkXOpenGLRenderWindow::CreateAWindow now and then under Xvfb -- rerun)

Reads ``fields.vtu``, the field file every method writes (chutefem/fieldfile.py: physical
coordinates y = xi h(x), the base and the surface included, short field names u, f, P,
gamma_dot, I, eta, v_seg; their units in summary.json). The layer is ~40 times longer than
thick, so y is stretched by ``--yscale`` (default: image aspect ~ 3.2:1) with a Transform
filter; the stretch is printed in the title. For f the paper's contour lines are drawn:
f = 0.2 black, 0.4 dark grey, 0.6 light grey, 0.8 white. Prints a one-line JSON summary
(field name, range, bounds in d) for tests.
"""

import argparse
import builtins
import json
import os
import sys

import paraview.simple as pvs  # pvpython / pvbatch provide it
from paraview.simple import (
    ColorBy,
    Contour,
    CreateView,
    GetColorTransferFunction,
    GetScalarBar,
    Render,
    SaveScreenshot,
    Show,
    Text,
    Transform,
)

FIELDS = {"f": "heavy volume fraction", "u": "u [sqrt(g d)]"}  # array -> scalar-bar title
CONTOURS = [(0.2, (0.0, 0.0, 0.0)), (0.4, (0.35, 0.35, 0.35)), (0.6, (0.75, 0.75, 0.75)), (0.8, (1.0, 1.0, 1.0))]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="a run folder holding fields.vtu")
    ap.add_argument("--out", default=None, help="PNG path (default: <run>/paraview_<field>.png)")
    ap.add_argument("--field", choices=sorted(FIELDS), default=None, help="default: f if present, else u")
    ap.add_argument("--yscale", type=float, default=None, help="vertical stretch (default: automatic)")
    ap.add_argument("--size", type=int, nargs=2, default=[1600, 500])
    a = ap.parse_args(argv)

    vtu = os.path.join(a.run, "fields.vtu")
    if not os.path.isfile(vtu):
        sys.exit(f"no fields.vtu in {a.run} (a run folder of chutefem run)")
    reader = pvs.XMLUnstructuredGridReader(FileName=[vtu])
    reader.UpdatePipeline()
    names = list(reader.PointData.keys())
    field = a.field or ("f" if "f" in names else "u")
    array = field
    if array not in names:
        sys.exit(f"{vtu}: no point array '{array}' (arrays: {names})")
    info = reader.GetDataInformation()
    xmin, xmax, ymin, ymax, _, _ = info.GetBounds()
    rng = reader.PointData[array].GetRange()
    w, hgt = a.size
    yscale = a.yscale or builtins.max(1.0, (xmax - xmin) / builtins.max(ymax - ymin, 1e-12) * 0.8 * hgt / w)

    stretched = Transform(Input=reader)
    stretched.Transform.Scale = [1.0, yscale, 1.0]

    view = CreateView("RenderView")
    view.ViewSize = [w, hgt]
    view.Background = [1.0, 1.0, 1.0]
    try:  # ParaView >= 5.10 keeps a palette; force the white background
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    view.OrientationAxesVisibility = 0
    disp = Show(stretched, view)
    ColorBy(disp, ("POINTS", array))
    lut = GetColorTransferFunction(array)
    if field == "f":
        lut.ApplyPreset("Viridis (matplotlib)", True)
        lut.InvertTransferFunction()  # as chutefem plot: viridis_r, heavy-rich dark
        lut.RescaleTransferFunction(0.0, 1.0)
    else:
        lut.ApplyPreset("Cool to Warm", True)
        lut.RescaleTransferFunction(rng[0], rng[1])
    disp.SetScalarBarVisibility(view, True)
    bar = GetScalarBar(lut, view)
    bar.Title = f"{array}: {FIELDS[field]}"
    bar.ComponentTitle = ""
    bar.TitleColor = [0, 0, 0]
    bar.LabelColor = [0, 0, 0]
    bar.Orientation = "Horizontal"
    bar.WindowLocation = "Lower Center"
    bar.ScalarBarLength = 0.4

    drawn = []
    if field == "f":
        for level, colour in CONTOURS:
            if rng[0] < level < rng[1]:
                c = Contour(Input=stretched, ContourBy=["POINTS", array], Isosurfaces=[level])
                cd = Show(c, view)
                ColorBy(cd, None)
                cd.AmbientColor = list(colour)
                cd.DiffuseColor = list(colour)
                cd.LineWidth = 2.0
                drawn.append(level)

    title = Text(Text=f"{array} on physical coordinates, x in [{xmin:g}, {xmax:g}] d, "
                      f"y in [0, {ymax:.3g}] d (y stretched x{yscale:.3g})"
                      + (f"; contours f = {', '.join(f'{lv:g}' for lv in drawn)}" if drawn else ""))
    td = Show(title, view)
    td.Color = [0, 0, 0]
    td.FontSize = 14
    td.WindowLocation = "Upper Center"

    view.InteractionMode = "2D"
    view.CameraParallelProjection = 1
    Render(view)  # the first render resets the camera: place it afterwards
    view.ResetCamera()
    cam = view.GetActiveCamera()
    cam.SetFocalPoint(0.5 * (xmin + xmax), 0.5 * (ymin + ymax) * yscale, 0.0)
    cam.SetPosition(0.5 * (xmin + xmax), 0.5 * (ymin + ymax) * yscale, 1.0)
    cam.SetViewUp(0.0, 1.0, 0.0)
    view.ResetCamera()
    aspect = w / hgt
    cam.SetParallelScale(builtins.max(0.5 * (ymax - ymin) * yscale / 0.6, 0.5 * (xmax - xmin) / aspect * 1.12))
    Render(view)
    out = a.out or os.path.join(a.run, f"paraview_{field}.png")
    SaveScreenshot(out, view, ImageResolution=[w, hgt])
    print(json.dumps({"png": out, "array": array, "range": list(rng), "arrays": names,
                      "bounds": [xmin, xmax, ymin, ymax], "yscale": yscale, "contours": drawn}))


if __name__ == "__main__":
    main()
