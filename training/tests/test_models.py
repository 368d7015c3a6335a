import torch

from nexus_training.config import AutoencoderConfig, DenoiserConfig
from nexus_training.data import MeshCollate, MeshDataset
from nexus_training.models.autoencoder import TopologyAutoencoder
from nexus_training.models.denoiser import TopologyDenoiser

AE = AutoencoderConfig(width=24, heads=2, encoder_blocks=1, decoder_layers=1, edge_width=8, face_width=6, latent=4)
DN = DenoiserConfig(width=24, heads=2, layers=2, latent=4)


def _perturb_zero_init(model):
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))


def test_autoencoder_shapes_and_padding_invariance(shards):
    torch.manual_seed(0)
    ds = MeshDataset(shards, "train")
    model = TopologyAutoencoder(AE).eval()
    col = MeshCollate(triplets=False)
    alone, padded = col([ds[0]]), col([ds[0], ds[1]])
    n = len(ds[0]["positions"])
    assert padded["positions"].shape[1] > n  # mesh 1 is larger, so mesh 0 gets padding
    with torch.no_grad():
        m1, lv1, z1 = model(alone, sample=False)
        m2, lv2, z2 = model(padded, sample=False)
    assert m1.shape == (1, n, 4) and z1.shape == (1, n, 14)
    assert torch.allclose(m1[0], m2[0, :n], atol=1e-5) and torch.allclose(z1[0], z2[0, :n], atol=1e-5)


def test_rope_only_models_are_translation_invariant():
    # RoPE alone sees relative positions only, so neither the decoder nor the denoiser can tell a shifted mesh from
    # the original (absolute position features, which broke this, were deleted: experiments/0013); a scaled mesh
    # changes the relative positions, so there the same check must fail
    torch.manual_seed(0)
    lat, pos = torch.randn(1, 9, 4), torch.rand(1, 9, 3) * 0.5
    dec = TopologyAutoencoder(AE).decoder.eval()
    dn = TopologyDenoiser(DN).eval()
    _perturb_zero_init(dn)
    t = torch.tensor([0.5])
    for moved, invariant in ((pos + 0.25, True), (pos * 1.5, False)):
        with torch.no_grad():
            pairs = [(dec(lat, pos), dec(lat, moved)), (dn(lat, t, pos), dn(lat, t, moved))]
        for a, b in pairs:
            assert torch.allclose(a, b, atol=1e-4) == invariant, invariant


def test_shared_embedding_repeats_the_edge_embedding(shards):
    cfg = AutoencoderConfig(**{**AE.__dict__, "shared": True, "face_width": 8})
    ds = MeshDataset(shards, "train")
    with torch.no_grad():
        _, _, z = TopologyAutoencoder(cfg).eval()(MeshCollate(triplets=False)([ds[0]]), sample=False)
    assert torch.equal(z[..., :8], z[..., 8:])


def test_denoiser_shapes_padding_invariance_and_condition():
    torch.manual_seed(0)
    model = TopologyDenoiser(DN).eval()
    _perturb_zero_init(model)
    x, pos = torch.randn(1, 7, 4), torch.rand(1, 7, 3) * 2 - 1
    t = torch.tensor([0.3])
    xp = torch.cat([x, torch.randn(1, 3, 4)], 1)
    pp = torch.cat([pos, torch.rand(1, 3, 3)], 1)
    mask = torch.tensor([[True] * 7 + [False] * 3])
    with torch.no_grad():
        v1 = model(x, t, pos)
        v2 = model(xp, t, pp, mask)
    assert v1.shape == (1, 7, 4)
    assert torch.allclose(v1, v2[:, :7], atol=1e-5)
    cond = TopologyDenoiser(DenoiserConfig(**{**DN.__dict__, "condition": 5})).eval()
    _perturb_zero_init(cond)
    with torch.no_grad():
        a = cond(x, t, pos, cond=torch.randn(1, 9, 5))
        b = cond(x, t, pos, cond=torch.randn(1, 9, 5))
    assert a.shape == (1, 7, 4) and not torch.allclose(a, b)


def test_rope_makes_attention_depend_on_relative_position():
    # translating every position by a whole number of cells changes nothing (RoPE is relative)
    torch.manual_seed(0)
    model = TopologyDenoiser(DN).eval()
    _perturb_zero_init(model)
    x, t = torch.randn(1, 6, 4), torch.tensor([0.5])
    pos = (torch.randint(0, 200, (1, 6, 3)).float() + 0.5) / 256 - 1
    with torch.no_grad():
        a = model(x, t, pos)
        b = model(x, t, pos + 10 / 256)
        c = model(x, t, pos * 0.5)
    assert torch.allclose(a, b, atol=1e-4) and not torch.allclose(a, c, atol=1e-4)
