"""Exit 0 when a PNG looks like a rendered viewer with plots, not a blank window.

Usage: not_blank.py SHOT.png
Checks the picture's size, that it has many distinct colours, that the plot
area (the middle of the window) is not flat, and that it holds plot lines
(saturated, non-blue pixels: the viewer's own chrome is grey, white and blue).
"""

import sys

from PIL import Image


def main(path: str) -> int:
    img = Image.open(path).convert("RGB")
    w, h = img.size
    colours = len(img.getcolors(maxcolors=1 << 20) or [])
    # The panels' area: the middle of the window.
    middle = img.crop((w // 6, h // 10, w * 5 // 6, h * 7 // 10))
    extrema = middle.getextrema()
    spread = max(hi - lo for lo, hi in extrema)
    # Plot lines are saturated colours; the viewer's chrome is grey, white and blue.
    px = list(middle.get_flattened_data() if hasattr(middle, "get_flattened_data") else middle.getdata())
    coloured = sum(1 for r, g, b in px if max(r, g, b) - min(r, g, b) > 80 and not (b > r and b > g)) / len(px)
    print(f"{w}x{h}, {colours} colours, middle spread {spread}, plot-line pixels {coloured:.2%}")
    ok = w >= 1000 and h >= 600 and colours > 500 and spread > 100 and coloured > 0.003
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
