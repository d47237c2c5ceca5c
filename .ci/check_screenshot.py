#!/usr/bin/env python3
"""Picture test for the drying_mud examples (3D and 2D): does the screenshot show dried mud AND open cracks?

Usage: check_screenshot.py SHOT.png [--light] [--exclude X0,Y0,X1,Y1]...
       check_screenshot.py SHOT.png --close-up X0,Y0,X1,Y1

The example writes SHOT.png.json beside the screenshot with the four window-pixel corners of each
mud patch. Inside each patch (its quad shrunk by 10% towards its centre, so the fixed rim and the
ground around it stay out, and leaving out any --exclude rectangle, e.g. the egui panel, and any
rectangle in the sidecar's "exclude" list, e.g. the example's grazing view) every
pixel is classified by its sRGB colour:

  mud:   brownish (R > B + 20, R >= G) and luma >= MUD_LUMA: lit, dried mud;
  crack: luma <= CRACK_LUMA: the dark crack floor seen through an open crack.

The check passes if, in every patch, the mud share is at least MIN_MUD and the crack share at
least MIN_CRACK (see the constants below for why these values), and if the light measurements
hold. The sidecar file also gives "probes": screen-space squares of ground regions inside the
patches (left out of the shares above): "rock_shadow" (in the rock's shadow) and "sunlit" in
the large patch, "lantern_near" (under the lantern) and "lantern_far" in the medium patch. The
brightness of the mud in a probe is the mean luma of its brightest 40% of pixels (a probe is
about half cell and half crack, so these are the cells, however they are lit). It requires
shadow <= MAX_SHADOW_RATIO x sunlit and near >= MIN_LANTERN_RATIO x far: the mud takes the
scene's shadows and point lights. With --light the probes must be there. Standard library only: the PNG
is decoded with zlib (8-bit RGB or RGBA, not interlaced, as Bevy's screenshots are).

With --close-up (drying_mud --view close-up: the large patch fills the window) the rectangle
given is checked instead of the patches: it must show mud and crack in the shares above, and its
plate edges must be smooth. Smoothness is measured on the crack mask (halved in each direction):
the pixels a morphological opening and a closing with a 9x9 square change, per pixel of the
mask's boundary, in full-size pixels: the teeth of an edge that steps along the lattice, each
about a tenth of a spacing deep or more. It must be at most MAX_TEETH.
"""

import json
import struct
import sys
import zlib

# Luma (0-255, Rec. 709 weights on sRGB values) of a mud pixel at least / a crack pixel at most.
# Measured on the example's screenshots: lit mud 100-170 (cell rims next to a crack, darkened
# on purpose, down to about 60), the live crack floor 30-39, the baked patch's crack floor 40-49
# (its normal map lights the crack walls), mud in the rock's shadow 55-58, the ground around the
# patches 70-95. The ground falls in neither class, so a patch that is not drawn cannot pass as
# mud or as crack.
MUD_LUMA = 100
CRACK_LUMA = 50
# Measured inside the patches: before the first cracks (40 frames, 3 s of game time) 99.9% mud
# and 0.1% crack; the mud preset's few large cells (the 3D example's large patch after 20 s, the
# 2D example after 24 s) 79% and 90% mud, 14% and 9% crack, now that a crack is drawn as wide as
# it opened (whole triangles made it 14% and 12%). The thresholds sit below those: a patch must
# still be mostly intact mud and show crack pixels fifty times the uncracked level.
MIN_MUD = 0.40
MIN_CRACK = 0.05
# Light measurements (see the docstring), measured under lavapipe: shadow / sunlit 0.42,
# near / far 1.25 (1.53 when cells curled up at their rims by default: the far probe's sunlit
# mud is brighter flat). Unlit or shadowless mud gives 1.0 for both.
MAX_SHADOW_RATIO = 0.7
MIN_LANTERN_RATIO = 1.15
# The close-up's teeth per boundary pixel (see the docstring), measured on drying_mud --frames 20
# --sim-fps 1 --view close-up --inset none over x 365..1280: 0.80 when cracked triangles were
# left out whole (staircase edges), 0.05 with the pieces' smooth edges and 0.07 with the default
# edge roughness.
MAX_TEETH = 0.3


def edge_teeth(rows, bpp, rect):
    """Teeth per boundary pixel of the crack mask in `rect` (x0, y0, x1, y1), and the mask's
    share of the rectangle."""
    x0, y0, x1, y1 = (int(v) for v in rect)
    w, h, r = (x1 - x0) // 2, (y1 - y0) // 2, 4

    def crack(x, y):
        p = rows[y][x * bpp : x * bpp + 3]
        return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2] <= CRACK_LUMA

    m = [
        [sum(crack(x0 + 2 * i + a, y0 + 2 * j + b) for a in (0, 1) for b in (0, 1)) >= 2 for i in range(w)]
        for j in range(h)
    ]

    def square(g, f):
        rows_done = [[f(row[max(0, i - r) : i + r + 1]) for i in range(w)] for row in g]
        cols = [[rows_done[j][i] for j in range(h)] for i in range(w)]
        return [[f(cols[i][max(0, j - r) : j + r + 1]) for i in range(w)] for j in range(h)]

    opening = square(square(m, min), max)
    closing = square(square(m, max), min)
    teeth = sum(
        (m[j][i] and not opening[j][i]) + (closing[j][i] and not m[j][i]) for j in range(h) for i in range(w)
    )
    boundary = sum(
        1
        for j in range(1, h - 1)
        for i in range(1, w - 1)
        if m[j][i] and not (m[j - 1][i] and m[j + 1][i] and m[j][i - 1] and m[j][i + 1])
    )
    share = sum(map(sum, m)) / (w * h)
    return 2 * teeth / max(boundary, 1), share


def check_close_up(rows, bpp, width, height, rect):
    x0, y0, x1, y1 = rect
    total = mud = crack = 0
    for y in range(int(y0), int(y1)):
        for x in range(int(x0), int(x1)):
            p = rows[y][x * bpp : x * bpp + 3]
            luma = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
            total += 1
            if luma <= CRACK_LUMA:
                crack += 1
            elif luma >= MUD_LUMA and p[0] > p[2] + 20 and p[0] >= p[1]:
                mud += 1
    m, c = mud / total, crack / total
    teeth, _ = edge_teeth(rows, bpp, rect)
    good = m >= MIN_MUD and c >= MIN_CRACK and teeth <= MAX_TEETH
    print(
        f"close-up: {total} pixels, mud {100 * m:.1f}% (min {100 * MIN_MUD:.0f}%), crack "
        f"{100 * c:.1f}% (min {100 * MIN_CRACK:.0f}%), edge teeth {teeth:.3f} per boundary pixel "
        f"(at most {MAX_TEETH}): {'ok' if good else 'FAIL'}"
    )
    return good


def read_png(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG file")
    pos, idat, header = 8, [], None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    width, height, depth, colour, _, _, interlace = header
    if depth != 8 or colour not in (2, 6) or interlace != 0:
        raise ValueError(f"{path}: unsupported PNG (depth {depth}, colour type {colour})")
    bpp = 3 if colour == 2 else 4
    raw = zlib.decompress(b"".join(idat))
    stride = width * bpp
    rows, prev = [], bytearray(stride)
    for y in range(height):
        start = y * (stride + 1)
        ftype = raw[start]
        line = bytearray(raw[start + 1 : start + 1 + stride])
        if ftype == 1:
            for i in range(bpp, stride):
                line[i] = (line[i] + line[i - bpp]) & 0xFF
        elif ftype == 2:
            line = bytearray((a + b) & 0xFF for a, b in zip(line, prev))
        elif ftype == 3:
            for i in range(stride):
                left = line[i - bpp] if i >= bpp else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 0xFF
        elif ftype == 4:
            for i in range(stride):
                a = line[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 0xFF
        rows.append(line)
        prev = line
    return width, height, bpp, rows


def span(poly, y):
    """x range of a convex polygon on the horizontal line y (None if it misses)."""
    xs = []
    for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1]):
        if (y0 <= y < y1) or (y1 <= y < y0):
            xs.append(x0 + (y - y0) * (x1 - x0) / (y1 - y0))
    return (min(xs), max(xs)) if len(xs) >= 2 else None


def inside(poly, x, y):
    """Whether (x, y) is inside a convex polygon."""
    s = span(poly, y)
    return s is not None and s[0] <= x < s[1]


def pixels(rows, bpp, width, height, poly):
    """(x, y, r, g, b, luma) of every pixel inside a convex polygon."""
    for y in range(max(0, int(min(p[1] for p in poly))), min(height, int(max(p[1] for p in poly)) + 1)):
        s = span(poly, y + 0.5)
        if s is None:
            continue
        row = rows[y]
        for x in range(max(0, int(s[0] + 0.5)), min(width, int(s[1] + 0.5))):
            r, g, b = row[x * bpp], row[x * bpp + 1], row[x * bpp + 2]
            yield x, y, r, g, b, 0.2126 * r + 0.7152 * g + 0.0722 * b


def lumas(rows, bpp, width, height, poly):
    """Luma of every pixel inside a convex polygon."""
    return [p[5] for p in pixels(rows, bpp, width, height, poly)]


def cell_brightness(values):
    """Mean of the brightest 40% of the values (None if there are too few)."""
    if len(values) < 100:
        return None
    top = sorted(values)[int(0.6 * len(values)) :]
    return sum(top) / len(top)


def check_light(rows, bpp, width, height, probes, required):
    """The light measurements; True when they hold (or the file has none and none is required)."""
    if not probes and not required:
        return True
    b = {name: cell_brightness(lumas(rows, bpp, width, height, q)) for name, q in probes.items()}
    ok = True
    for dark, bright, limit, what in [
        ("rock_shadow", "sunlit", MAX_SHADOW_RATIO, "at most"),
        ("lantern_near", "lantern_far", MIN_LANTERN_RATIO, "at least"),
    ]:
        if b.get(dark) is None or b.get(bright) is None:
            print(f"light: {dark} / {bright}: a probe is missing or off screen: FAIL")
            ok = False
            continue
        ratio = b[dark] / b[bright]
        good = ratio <= limit if what == "at most" else ratio >= limit
        ok &= good
        print(
            f"light: {dark} {b[dark]:.1f} / {bright} {b[bright]:.1f} = {ratio:.2f} "
            f"({what} {limit}): {'ok' if good else 'FAIL'}"
        )
    return ok


def main(argv):
    path, excludes, light, close_up = None, [], False, None
    args = iter(argv[1:])
    for a in args:
        if a == "--light":
            light = True
        elif a == "--close-up":
            close_up = [float(v) for v in next(args).split(",")]
        elif a == "--exclude":
            excludes.append([float(v) for v in next(args).split(",")])
        else:
            path = a
    if path is None:
        print(__doc__)
        return 2
    width, height, bpp, rows = read_png(path)
    if close_up is not None:
        print(f"{path}: {width}x{height}")
        ok = check_close_up(rows, bpp, width, height, close_up)
        print("picture check:", "passed" if ok else "FAILED")
        return 0 if ok else 1
    with open(path + ".json") as f:
        sidecar = json.load(f)
    patches = sidecar["patches"]
    # Rectangles the example draws something else over (its grazing view).
    excludes += sidecar.get("exclude", [])
    probes = {k: [tuple(p) for p in v] for k, v in sidecar.get("probes", {}).items() if len(v) == 4}
    ok = True
    print(f"{path}: {width}x{height}")
    for n, quad in enumerate(patches, 1):
        if len(quad) != 4:
            print(f"patch {n}: not fully on screen, skipped")
            continue
        cx = sum(p[0] for p in quad) / 4
        cy = sum(p[1] for p in quad) / 4
        poly = [(cx + 0.9 * (x - cx), cy + 0.9 * (y - cy)) for x, y in quad]
        total = mud = crack = 0
        for x, y, r, g, b, luma in pixels(rows, bpp, width, height, poly):
            if any(e[0] <= x < e[2] and e[1] <= y < e[3] for e in excludes):
                continue
            if any(inside(q, x + 0.5, y + 0.5) for q in probes.values()):
                continue
            total += 1
            if luma <= CRACK_LUMA:
                crack += 1
            elif luma >= MUD_LUMA and r > b + 20 and r >= g:
                mud += 1
        if total < 1000:
            print(f"patch {n}: only {total} pixels visible, skipped")
            continue
        m, c = mud / total, crack / total
        good = m >= MIN_MUD and c >= MIN_CRACK
        ok &= good
        print(
            f"patch {n}: {total} pixels, mud {100 * m:.1f}% (min {100 * MIN_MUD:.0f}%), "
            f"crack {100 * c:.1f}% (min {100 * MIN_CRACK:.0f}%): {'ok' if good else 'FAIL'}"
        )
    ok &= check_light(rows, bpp, width, height, probes, light)
    print("picture check:", "passed" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
