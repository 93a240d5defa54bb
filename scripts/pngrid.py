"""Tiny PNG reader and writer (standard library only) to put reconstruction frames side by side.

Reads 8- or 16-bit grey, RGB or RGBA, non-interlaced PNGs (every filter type), writes 8-bit RGB.
Used by scripts/quality.py for the example-frame grids of QUALITY.md.
"""

import struct
import zlib


def read_png(path):
    """(width, height, rows): rows[y] is a bytearray of 8-bit R, G, B values."""
    data = pathlike_bytes(path)
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos, idat, head = 8, bytearray(), None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            head = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    w, h, depth, colour, _, _, interlace = head
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(colour)
    if channels is None or depth not in (8, 16) or interlace:
        raise ValueError(f"{path}: PNG colour type {colour}, depth {depth}, interlace {interlace} not handled")
    bpp = channels * depth // 8
    stride = w * bpp
    raw = zlib.decompress(bytes(idat))
    prev = bytearray(stride)
    rows = []
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pr) & 255
        prev = line
        step = depth // 8
        rgb = bytearray()
        for x in range(w):
            px = [line[(x * channels + k) * step] for k in range(channels)]
            rgb += bytes(px[:3]) if channels >= 3 else bytes([px[0]] * 3)
        rows.append(rgb)
    return w, h, rows


def pathlike_bytes(path):
    with open(path, "rb") as f:
        return f.read()


def write_png(path, w, h, rows):
    """Writes 8-bit RGB rows (each a bytes-like of 3 · w values)."""
    raw = b"".join(b"\x00" + bytes(r) for r in rows)

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def grid(path, cells, gap=2):
    """Writes the images `cells` (a list of rows, each a list of PNG paths of equal size) as one
    PNG, `gap` white pixels between them."""
    images = [[read_png(p) for p in row] for row in cells]
    w, h, _ = images[0][0]
    cols = max(len(r) for r in images)
    W, H = cols * w + (cols - 1) * gap, len(images) * h + (len(images) - 1) * gap
    out = [bytearray(b"\xff" * (3 * W)) for _ in range(H)]
    for r, row in enumerate(images):
        for c, (iw, ih, px) in enumerate(row):
            if (iw, ih) != (w, h):
                raise ValueError(f"{cells[r][c]}: {iw}x{ih}, the grid's cells are {w}x{h}")
            x0, y0 = c * (w + gap), r * (h + gap)
            for y in range(h):
                out[y0 + y][3 * x0:3 * (x0 + w)] = px[y]
    write_png(path, W, H, out)
