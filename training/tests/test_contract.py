"""The bundle contract that the export reads (engine/contract.json, shared with the engine)."""

from nexus_training import contract
from nexus_training.latent.export import SPECS
from nexus_training.predictor.export import NAME as PREDICTOR
from nexus_training.vertex.export import SPECS as VERTEX_SPECS


def test_every_model_the_exports_write_is_in_the_contract_and_nothing_else():
    assert set(SPECS) | set(VERTEX_SPECS) | {PREDICTOR} == set(contract.models())


def test_shapes_resolve_dims_and_sums_and_keep_dynamic_axes():
    inputs, outputs = contract.shapes("topology_decoder", {"latent": 8, "edge_width": 6, "face_width": 4})
    assert inputs == [["V", 8], ["V", 3]] and outputs == [["V", 10]]
    assert contract.dynamic_axes("vertex_denoiser") == {"bits": {0: "N"}, "parents": {0: "N"}, "near": {0: "N"},
                                                        "condition": {0: "M"}, "velocity": {0: "N"}}
    assert contract.names("condition_encoder") == (["points", "queries"], ["condition"])
