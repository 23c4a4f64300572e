"""Draw resources/icon.png: a cornea seen from above, coloured by a curvature-like field."""
# Run from the repository root: python tools/make_icon.py
import numpy as np
from matplotlib import colormaps
from PIL import Image

n = 256
y, x = np.mgrid[0:n, 0:n]
u, v = (x - n / 2 + 0.5) / (n * 0.44), (y - n / 2 + 0.5) / (n * 0.44)
r2 = u**2 + v**2
# mean-curvature-like field of test A: a smooth dome with a bump at (0.3, 0.3)
field = 0.6 - 0.25 * r2 + 0.55 * np.exp(-((u - 0.3) ** 2 + (v - 0.3) ** 2) / 0.05)
field = (field - field[r2 <= 1].min()) / np.ptp(field[r2 <= 1])
rgba = colormaps["plasma"](field)
# shading of a dome lit from the upper left
nz = np.sqrt(np.clip(1 - 0.6 * r2, 0, 1))
light = np.clip(0.55 + 0.45 * (nz * 0.8 - 0.35 * u - 0.35 * v), 0, 1)
rgba[..., :3] *= light[..., None]
edge = np.clip((1.0 - np.sqrt(r2)) * n * 0.44, 0, 1)  # anti-aliased rim
rgba[..., 3] = edge
# a thin dark ring at the rim (the aperture)
ring = np.clip(1 - np.abs(np.sqrt(r2) - 0.985) * n * 0.44 / 2.0, 0, 1) * edge
rgba[..., :3] = rgba[..., :3] * (1 - ring[..., None]) + 0.12 * ring[..., None]
Image.fromarray((rgba * 255).astype(np.uint8), "RGBA").save("resources/icon.png")
