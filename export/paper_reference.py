"""The paper's published rows (TOL-paper.tex, Tabs. 2 and 4 and sec. 5.5), measured by its authors on TOL-N.

Reference figures only, shown beside ours in docs/RESULTS.md and never mixed with them: different data (Singapore
and Boston, Z about 3.4K), pretrained backbones, two RTX 4090 GPUs.
"""

from __future__ import annotations

PAPER_DATA = "TOL-N val (paper)"

# method, backbone, R@1/5/10 at eta 25 m, R@1/5/10 at eta 10 m
PLACE_RECOGNITION = (
    ("GOTPR", "GNN", (11.53, 22.91, 29.91), (6.39, 14.36, 18.91)),
    ("CT2Loc", "CLIP-B32", (13.92, 31.28, 38.87), (6.77, 17.60, 24.31)),
    ("CT2Loc", "CLIP-B16", (18.24, 35.34, 44.50), (8.75, 20.02, 27.63)),
    ("TOLoc", "CLIP-B32", (24.80, 37.61, 45.00), (12.11, 23.78, 28.95)),
    ("TOLoc", "CLIP-B16", (26.29, 40.06, 45.93), (15.87, 26.79, 32.21)),
    ("TOLoc", "SigLIP-224", (26.76, 40.44, 46.60), (14.15, 27.11, 32.62)),
    ("TOLoc", "SigLIP-384", (27.60, 39.33, 47.86), (17.25, 27.52, 32.68)),
)

# method, PE head, SR@5/10/25 m, LE@5/10/25 %
LOCALIZATION = (
    ("GOTPR", "none", (2.42, 6.39, 11.53), (8.42, 17.97, 178.03)),
    ("CT2Loc-B32", "none", (2.16, 7.32, 15.35), (8.67, 13.51, 111.95)),
    ("CT2Loc-B16", "none", (2.19, 8.75, 18.23), (7.17, 11.02, 76.67)),
    ("TOLoc-C-B32", "none", (3.74, 12.11, 24.80), (5.99, 8.62, 26.16)),
    ("TOLoc-C-B16", "none", (5.19, 15.87, 26.29), (4.94, 6.92, 19.40)),
    ("TOLoc-S-B224", "none", (4.76, 14.15, 26.76), (5.14, 7.88, 20.29)),
    ("TOLoc-S-B384", "none", (6.22, 17.25, 27.60), (4.50, 6.97, 17.25)),
    ("TOLoc-C-B32", "CLS", (3.36, 11.79, 21.97), (6.19, 9.02, 46.54)),
    ("TOLoc-C-B32", "MLP", (7.00, 13.74, 21.59), (4.26, 6.84, 45.85)),
    ("TOLoc-C-B32", "TOA", (7.21, 17.01, 24.63), (4.07, 6.58, 26.44)),
    ("TOLoc-C-B16", "TOA", (8.72, 18.68, 26.55), (3.51, 5.38, 18.53)),
    ("TOLoc-S-B224", "TOA", (6.42, 17.30, 26.82), (4.35, 6.56, 18.59)),
    ("TOLoc-S-B384", "TOA", (6.83, 18.65, 28.10), (4.30, 6.43, 15.75)),
)

# TOLoc-C-B32 on an RTX 4090 (sec. 5.5): milliseconds per query, and parameters
RUNTIME_MS = {"text encoder": 52.35, "map encoder": 18.01, "PE (TOA)": 2.80}
RUNTIME_PARAMETERS = "176M"

# Cross-scene generalization on TOL-K360 (Tabs. gen_pr_n and gen_loc_k): sequence names, then TOLoc rows
# (backbone, R@1 at eta 25 m per sequence) and (variant with TOA, SR@10 m per sequence)
CROSS_CITY_SEQUENCES = ("00", "02", "03", "04", "05", "06", "07", "08", "09", "10", "18")
CROSS_CITY_R1 = (
    ("TOLoc SigLIP-224", (13.26, 9.83, 35.35, 10.41, 14.37, 11.04, 16.44, 16.19, 13.92, 26.07, 20.01)),
    ("TOLoc SigLIP-384", (9.81, 11.15, 40.69, 12.72, 15.29, 11.64, 17.47, 17.68, 14.19, 25.88, 19.55)),
)
CROSS_CITY_SR10 = (
    ("TOLoc-S-B224 + TOA", (7.41, 6.87, 20.50, 6.31, 8.50, 7.82, 8.20, 11.06, 9.19, 16.09, 11.46)),
    ("TOLoc-S-B384 + TOA", (4.46, 7.49, 26.73, 7.95, 10.00, 8.07, 9.52, 12.16, 10.89, 13.62, 8.93)),
)
