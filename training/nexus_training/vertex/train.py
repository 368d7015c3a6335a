"""Training of the vertex stage: the teacher (condition encoder + vertex denoiser, jointly) and the few-step student.

    python -m nexus_training.vertex.train --stage teacher --config tiny --data SHARDS --out runs/vertex-teacher
    python -m nexus_training.vertex.train --stage student --config tiny --data SHARDS --out runs/vertex-student \
        --teacher runs/vertex-teacher/ckpt.pt
    torchrun --nproc_per_node 8 -m nexus_training.vertex.train ...   # DDP (gloo on CPU, nccl on CUDA)

Teacher: rectified flow on the analog child bits of one random level per mesh (x_t = (1-t) x0 + t e,
v = e - x0, x0 = 2b - 1, uniform t), the parents taken from the true octree; the network predicts
x0 (loss: MSE to x0) and outputs the velocity (x_t - x0_hat) / t. Student: one round of reflow
initialized from the teacher: pairs (e, x0') where x0' is the teacher's `teacher_steps`-step Euler
sample from e at the same true parents and condition; the student learns the straight flow from e
to x0' (x0-prediction of x0' on x_t = (1-t) x0' + t e), half of the t drawn on its own sampling grid. Plumbing (process
group, JSONL log, checkpoints, `--resume`, SIGINT, the loop) is `run.py`'s, as for the topology stages.
"""

from __future__ import annotations

import torch

from .. import config as C
from ..data import MeshDataset, to_device
from ..models.vertex import VertexModel
from ..run import checkpoint_state, epochs, fit, hardware, load_checkpoint, make_optimizer, run_arguments, start_run
from .data import VertexCollate, collate_samples, validation_samples


def load_vertex(path, device="cpu") -> tuple[VertexModel, dict]:
    return load_checkpoint(path, VertexModel, C.VertexConfig, "vertex", device)


def masked_mse(v, target, mask):
    """Mean over samples of each sample's mean over its real tokens: every (mesh, level) sample weighs the
    same, so a coarse level with a few tokens is not drowned by the thousands of tokens of the deep ones."""
    m = mask.unsqueeze(-1).float()
    per_sample = (((v - target) ** 2) * m).sum((1, 2)) / (m.sum((1, 2)) * v.shape[-1]).clamp(min=1.0)
    return per_sample.mean()


def sample_t(B: int, device, grid: int = 0) -> torch.Tensor:
    """Uniform t; with `grid` > 0, half of the batch takes a random point of the grid 1, 1-1/grid, …"""
    t = torch.rand(B, device=device)
    if grid > 0:
        on_grid = 1.0 - torch.randint(0, grid, (B,), device=device).float() / grid
        t = torch.where(torch.rand(B, device=device) < 0.5, on_grid, t)
    return t


@torch.no_grad()
def teacher_pairs(teacher: VertexModel, batch: dict, steps: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(e, x0'): noise and the teacher's Euler sample from it at the batch's true parents."""
    cond = teacher.encoder(batch["points"], batch["queries"])
    e = torch.randn_like(batch["bits"])
    x = e
    B = x.shape[0]
    for i in range(steps):
        t = torch.full((B,), 1.0 - i / steps, device=x.device)
        v = teacher.denoiser(x, t, batch["level"], batch["parents"], batch["near"], cond, batch["faces"],
                             batch["token_mask"])
        x = x - v / steps
    return e, x


def flow_loss(net, batch: dict, x0, e, t):
    """MSE of the x0 prediction at x_t = (1-t) x0 + t e (the velocity MSE weighted by t^2)."""
    xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * e
    return masked_mse(net(batch, xt, t), x0, batch["token_mask"])


@torch.no_grad()
def validate(model: VertexModel, samples: list[dict], steps: int, device, seed: int = 0, batch: int = 8) -> dict:
    """Teacher-forced: x0 MSE against the true bits (random t), and after `steps` Euler steps from noise with the
    consistency rule, the share of wrong child bits and of wrong occupancy bytes (per level too)."""
    model.eval()
    g = torch.Generator().manual_seed(seed)
    loss_sum, n_loss, wrong_bits, wrong_bytes, tokens = 0.0, 0, 0, 0, 0
    per_level: dict[int, list[int]] = {}
    for i in range(0, len(samples), batch):
        b = to_device(collate_samples(samples[i:i + batch]), device)
        x0, mask = b["bits"], b["token_mask"]
        B = x0.shape[0]
        e = torch.randn(x0.shape, generator=g).to(device)
        t = torch.rand(B, generator=g).to(device)
        loss_sum += float(flow_loss(model, b, x0, e, t)) * B
        n_loss += B
        cond = model.encoder(b["points"], b["queries"])
        x = torch.randn(x0.shape, generator=g).to(device)
        for k in range(steps):
            tk = torch.full((B,), 1.0 - k / steps, device=device)
            x = x - model.denoiser(x, tk, b["level"], b["parents"], b["near"], cond, b["faces"], mask) / steps
        on = x > 0
        empty = ~on.any(-1, keepdim=True)
        on = on | (empty & (torch.nn.functional.one_hot(x.argmax(-1), 8) > 0))
        bad = (on != (x0 > 0)) & mask[..., None]
        wrong_bits += int(bad.sum())
        bad_byte = bad.any(-1) & mask
        wrong_bytes += int(bad_byte.sum())
        tokens += int(mask.sum())
        for j in range(B):
            lv = int(b["level"][j])
            acc = per_level.setdefault(lv, [0, 0])
            acc[0] += int(bad_byte[j].sum())
            acc[1] += int(mask[j].sum())
    model.train()
    return {"x0_mse": loss_sum / n_loss, "bit_error": wrong_bits / (8 * tokens), "byte_error": wrong_bytes / tokens,
            "steps": steps, "samples": len(samples),
            "byte_error_by_level": {str(k): round(v[0] / v[1], 4) for k, v in sorted(per_level.items())}}


def fit_vertex(args, run, resume, cfg, stage: str, targets, val_steps: int, init: VertexModel | None = None,
               extra: dict | None = None) -> dict:
    """The vertex model of `cfg` (from `init`'s weights when given and not resuming) trained on
    `flow_loss` at `targets(batch) -> (x0, e, t)`, validated with `val_steps` Euler steps."""
    t, v = cfg.train, cfg.vertex
    train_ds = MeshDataset(args.data, "train", limit=args.limit, points=True)
    val_ds = MeshDataset(args.data, args.val_split, limit=t.val_meshes, points=True)
    run.log({"event": "start", "stage": stage, "config": C.to_dict(cfg), "train_meshes": len(train_ds),
             "val_meshes": len(val_ds), "world": run.world, "hardware": hardware(), "resume": resume is not None})
    model = VertexModel(v).to(run.device)
    if init is not None and resume is None:
        model.load_state_dict(init.state_dict())
    opt, net, step, seconds = make_optimizer(model, t, run, resume)
    collate = VertexCollate(v, t, seed=t.seed * 7919 + run.rank + step)
    val_samples = validation_samples(val_ds.meshes, v, t.max_tokens, seed=t.seed)
    info = run.info(args.data, t) | (extra or {})

    def loss_fn(batch):
        x0, e, tt = targets(batch)
        loss = flow_loss(net, batch, x0, e, tt)
        return loss, {"loss": loss.item(), "tokens": int(batch["token_mask"].sum())}

    def save(step, seconds, val):
        run.save(checkpoint_state(stage, cfg, model, opt, step, seconds, val, info))

    return fit(run, t, model, opt, epochs(train_ds, t, run, collate, step), loss_fn,
               lambda: validate(model, val_samples, val_steps, run.device, t.seed), save, step, seconds,
               resume.get("val") if resume else None, max_minutes=t.max_minutes, stop_at=args.stop_at)


def train_teacher(args) -> dict:
    """The teacher: x0 = the true child bits, uniform t."""
    run, resume, cfg = start_run(args, C.vertex_from_dict, C.get_vertex_config)

    def targets(batch):
        x0 = batch["bits"]
        return x0, torch.randn_like(x0), sample_t(x0.shape[0], run.device)

    return fit_vertex(args, run, resume, cfg, "teacher", targets, cfg.train.teacher_steps)


def train_student(args) -> dict:
    """The student: initialized from the frozen teacher, x0 = the teacher's `teacher_steps`-step sample from e,
    half of the t on the student's own sampling grid."""
    run, resume, cfg = start_run(args, C.vertex_from_dict, C.get_vertex_config)
    t = cfg.train
    if not args.teacher:
        raise SystemExit("--stage student needs --teacher CKPT")
    teacher, teacher_ck = load_vertex(args.teacher, run.device)
    teacher.requires_grad_(False)
    cfg.vertex = teacher.cfg

    def targets(batch):
        e, x0 = teacher_pairs(teacher, batch, t.teacher_steps)
        return x0, e, sample_t(x0.shape[0], run.device, grid=t.student_steps)

    extra = {"teacher_path": str(args.teacher), "teacher_step": teacher_ck["step"],
             "teacher_seconds": teacher_ck["seconds"], "teacher_val": teacher_ck.get("val")}
    return fit_vertex(args, run, resume, cfg, "student", targets, t.student_steps, teacher, extra)


STAGES = {"teacher": train_teacher, "student": train_student}


def main(argv=None):
    ap = run_arguments(__doc__, list(STAGES), C.VERTEX_SIZES, "train.batch_size=4")
    ap.add_argument("--teacher", help="trained teacher checkpoint (student stage)")
    args = ap.parse_args(argv)
    STAGES[args.stage](args)


if __name__ == "__main__":
    main()
