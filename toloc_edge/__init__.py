"""toloc-edge: offline text-to-OpenStreetMap localization on CPU."""

__version__ = "0.1.0"
