#!/usr/bin/env python3
"""Draws HaemoLab's icons (a red heart with a white pressure-volume loop on white)
as PNG files, with the standard library only (zlib + struct), and a favicon.ico
that embeds the 32 px PNG. Run once: `python3 .ci/make-icons.py`; the results
are committed under assets/icons/."""
import math
import os
import struct
import zlib

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "assets", "icons")
RED = (200, 16, 46)
WHITE = (255, 255, 255)


def inside_heart(x, y):
    # Classic implicit heart: (x^2 + y^2 - 1)^3 - x^2 y^3 <= 0, x,y in about [-1.3, 1.3].
    a = x * x + y * y - 1.0
    return a * a * a - x * x * y * y * y <= 0.0


def on_loop(x, y, w):
    # A rounded-rectangle "PV loop" outline centred a little below the heart's middle.
    cx, cy, hw, hh, r = 0.0, 0.2, 0.5, 0.36, 0.14
    dx, dy = abs(x - cx) - (hw - r), abs(y - cy) - (hh - r)
    d = math.hypot(max(dx, 0.0), max(dy, 0.0)) + min(max(dx, dy), 0.0) - r
    return abs(d) <= w


def pixel(size, px, py, margin, sub=4):
    acc = [0.0, 0.0, 0.0]
    for sy in range(sub):
        for sx in range(sub):
            u = (px + (sx + 0.5) / sub) / size
            v = (py + (sy + 0.5) / sub) / size
            # map to heart coordinates, y up
            x = (u - 0.5) * 2.6 / margin
            y = -(v - 0.5) * 2.6 / margin + 0.12
            c = WHITE
            if inside_heart(x, y):
                c = WHITE if on_loop(x, y, 0.065) else RED
            for i in range(3):
                acc[i] += c[i]
    n = sub * sub
    return bytes(int(round(a / n)) for a in acc)


def png(size, margin=1.0):
    rows = []
    for py in range(size):
        row = bytearray(b"\x00")
        for px in range(size):
            row += pixel(size, px, py, margin)
        rows.append(bytes(row))
    raw = b"".join(rows)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


def main():
    os.makedirs(OUT, exist_ok=True)
    files = {
        "icon-192.png": png(192),
        "icon-512.png": png(512),
        # maskable: the glyph inside the central 80 % safe zone
        "icon-maskable-512.png": png(512, margin=0.75),
        "favicon-32.png": png(32),
        "apple-touch-icon.png": png(180),
    }
    for name, data in files.items():
        with open(os.path.join(OUT, name), "wb") as f:
            f.write(data)
    fav = files["favicon-32.png"]
    ico = struct.pack("<HHH", 0, 1, 1) + struct.pack("<BBBBHHII", 32, 32, 0, 0, 1, 32, len(fav), 22) + fav
    with open(os.path.join(OUT, "favicon.ico"), "wb") as f:
        f.write(ico)
    print("wrote", ", ".join(list(files) + ["favicon.ico"]), "to", os.path.normpath(OUT))


if __name__ == "__main__":
    main()
