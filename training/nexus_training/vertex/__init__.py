"""The vertex stage: samples of (mesh, octree level) (`data.py`), the teacher and the few-step student
(`train.py`), coarse-to-fine sampling and its metrics (`sample.py`), val evaluation (`eval.py`) and ONNX export
into the generation bundle (`export.py`)."""
