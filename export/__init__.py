"""The build side: TOLoc model (torch + open_clip), two-stage training, evaluation, ONNX export, bundle packing."""
