"""Evaluation of mesh generators on a data split, after the paper's protocol.

`tools/eval_set.py` is the command. The modules here are split so that the
pure parts (the data list, the summary tables, the geometry helpers) import
with numpy alone; open3d and matplotlib are imported only by `baselines` and
`render`.
"""
