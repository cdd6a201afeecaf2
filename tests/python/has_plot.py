"""Exit 0 when a PNG figure holds plotted data: a white page with enough
saturated pixels (lines, bars) and text (dark pixels), not an empty frame.

Usage: has_plot.py FIGURE.png
"""

import sys

from PIL import Image


def main(path: str) -> int:
    img = Image.open(path).convert("RGB")
    w, h = img.size
    px = list(img.get_flattened_data() if hasattr(img, "get_flattened_data") else img.getdata())
    coloured = sum(1 for r, g, b in px if max(r, g, b) - min(r, g, b) > 80) / len(px)
    dark = sum(1 for r, g, b in px if max(r, g, b) < 80) / len(px)
    print(f"{w}x{h}, coloured {coloured:.2%}, dark {dark:.2%}")
    return 0 if w >= 800 and h >= 500 and coloured > 0.005 and dark > 0.002 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
