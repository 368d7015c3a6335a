"""What every training run shares: the process group (DDP under torchrun), the JSONL log, checkpoints (save, load,
resume), the lr schedule, the optimizer step, the data loader, the training loop and the val summary table.

A stage's `train_<model>` function builds its model, loss and validation and hands them to `fit`; the loop never
calls back into a stage by name. Under `torchrun --nproc_per_node N` each process trains on its share of the
meshes (gloo on CPU, nccl on CUDA); only rank 0 validates, logs and writes checkpoints.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

from . import config as C
from .data import dataset_info, to_device
from .losses import f1_from_counts

FACE_BUCKETS = (0, 100, 500, 1000, 2000, 10**9)  # face-count bucket edges of the validation table


def hardware() -> str:
    if torch.cuda.is_available():
        return f"{torch.cuda.device_count()}x {torch.cuda.get_device_name(0)}"
    return f"CPU {platform.processor() or platform.machine()}, {torch.get_num_threads()} thread(s)"


class Run:
    """Process group, JSONL log and checkpoint files of one run folder."""

    def __init__(self, out: Path):
        self.distributed = "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1
        if self.distributed:
            backend = "nccl" if torch.cuda.is_available() else "gloo"
            dist.init_process_group(backend)
            self.rank, self.world = dist.get_rank(), dist.get_world_size()
            local = int(os.environ.get("LOCAL_RANK", 0))
            if torch.cuda.is_available():
                torch.cuda.set_device(local)
            self.device = torch.device(f"cuda:{local}" if torch.cuda.is_available() else "cpu")
        else:
            self.rank, self.world = 0, 1
            self.device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        self.out = out
        self.main = self.rank == 0
        if self.main:
            out.mkdir(parents=True, exist_ok=True)

    def log(self, row: dict) -> None:
        if self.main:
            with open(self.out / "log.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
            print(json.dumps(row), flush=True)

    def save(self, state: dict, name: str = "ckpt.pt") -> None:
        if self.main:
            tmp = self.out / (name + ".tmp")
            torch.save(state, tmp)
            os.replace(tmp, self.out / name)

    def info(self, data, t) -> dict:
        """What every checkpoint records of the run besides its weights."""
        return {"dataset": dataset_info(data), "hardware": hardware(), "seed": t.seed, "world": self.world}

    def close(self) -> None:
        if self.distributed:
            dist.destroy_process_group()


def run_arguments(doc: str, stages: list[str], sizes, set_example: str) -> argparse.ArgumentParser:
    """The options every training script shares; each adds its own checkpoint input."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stage", choices=stages, required=True)
    ap.add_argument("--config", default="tiny", choices=sorted(sizes))
    run_folder_arguments(ap, set_example)
    ap.add_argument("--val-split", default="val", help="split used for validation")
    return ap


def run_folder_arguments(ap: argparse.ArgumentParser, set_example: str) -> None:
    """The data, the run folder, its length and resuming, `--set` and `--limit`: what every stage's command reads."""
    ap.add_argument("--data", required=True, help="folder of shards written by `nexus prepare`")
    ap.add_argument("--out", required=True, help="run folder (ckpt.pt, log.jsonl)")
    ap.add_argument("--steps", type=int, help="override train.steps")
    ap.add_argument("--stop-at", type=int, default=0, metavar="STEP",
                    help="stop with a checkpoint at this step (the schedule stays train.steps long)")
    ap.add_argument("--resume", action="store_true", help="continue from OUT/ckpt.pt when it exists")
    ap.add_argument("--set", action="append", help=f"override, e.g. --set {set_example}")
    ap.add_argument("--limit", type=int, help="use only the first N train meshes (debugging, overfitting)")


def apply_overrides(cfg, pairs: list[str]) -> None:
    """`section.field=value` overrides, e.g. autoencoder.interval=euclidean or train.steps=100."""
    for pair in pairs:
        key, value = pair.split("=", 1)
        section, name = key.split(".", 1)
        obj = getattr(cfg, section)
        old = getattr(obj, name)
        setattr(obj, name, type(old)(value) if not isinstance(old, bool) else value.lower() in ("1", "true"))


def start_run(args, from_dict, get_config):
    """The run folder, the checkpoint to resume (or None) and the config: the checkpoint's when
    resuming, else the named size; then the `--set` overrides (so a resumed run can get, say, a
    longer time limit), `--steps`, seeds and threads."""
    run = Run(Path(args.out))
    ckpt_path = Path(args.out) / "ckpt.pt"
    resume = None
    if args.resume and ckpt_path.exists():
        resume = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        cfg = from_dict(resume["config"])
    else:
        cfg = get_config(args.config)
    apply_overrides(cfg, args.set or [])
    if args.steps is not None:
        cfg.train.steps = args.steps
    t = cfg.train
    torch.manual_seed(t.seed + run.rank)
    np.random.seed(t.seed + run.rank)
    if run.device.type == "cpu":
        torch.set_num_threads(t.threads)
    return run, resume, cfg


def load_checkpoint(path, model_class, config_class, section: str, device="cpu"):
    """(model in eval mode on `device`, checkpoint dict): `model_class` built from the `section` of the
    checkpoint's recorded config (less the deleted options it has off), with its weights."""
    ck = torch.load(path, map_location="cpu", weights_only=False)
    model = model_class(config_class(**C.without_deleted(section, ck["config"][section])))
    model.load_state_dict(ck["model"])
    return model.to(device).eval(), ck


def checkpoint_state(stage: str, cfg, model, opt, step: int, seconds: float, val, info: dict) -> dict:
    """The checkpoint of a `start_run` run: its config beside the weights, the optimizer, the progress, the last
    val figures and `Run.info`; stages add their own keys."""
    return {"stage": stage, "config": C.to_dict(cfg), "model": model.state_dict(), "optimizer": opt.state_dict(),
            "step": step, "seconds": seconds, "val": val} | info


def make_optimizer(model, t, run: Run, resume, find_unused: bool = False):
    """AdamW, restored with the model from `resume`; the (DDP-wrapped under torchrun) net, step, seconds."""
    opt = torch.optim.AdamW(model.parameters(), lr=t.lr, weight_decay=t.weight_decay, betas=(0.9, 0.99))
    step, seconds = 0, 0.0
    if resume is not None:
        model.load_state_dict(resume["model"])
        if "optimizer" in resume:  # absent from checkpoints rebuilt by import_bundle: a fresh AdamW
            opt.load_state_dict(resume["optimizer"])
        step, seconds = resume["step"], resume["seconds"]
    net = model
    if run.distributed:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[run.device.index] if run.device.type == "cuda" else None,
            find_unused_parameters=find_unused)
    return opt, net, step, seconds


def lr_at(step: int, t) -> float:
    """Linear warmup to `t.lr`, then a cosine down to a tenth of it at `t.steps`."""
    if step < t.warmup:
        return t.lr * (step + 1) / t.warmup
    p = min(1.0, (step - t.warmup) / max(1, t.steps - t.warmup))
    return t.lr * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * p)))


def optimizer_step(opt, model, loss, grad_clip: float) -> float:
    """Backward, global-norm clip and one optimizer step; the gradient norm before clipping."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    gn = torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    opt.step()
    return float(gn)


def make_loader(ds, t, run: Run, collate, epoch: int):
    """One epoch of `ds` in batches of `t.batch_size` per process, shuffled by (seed, epoch)."""
    if run.distributed:
        sampler = DistributedSampler(ds, num_replicas=run.world, rank=run.rank, shuffle=True, seed=t.seed)
        sampler.set_epoch(epoch)
    else:
        g = torch.Generator().manual_seed(t.seed * 1000003 + epoch)
        sampler = RandomSampler(ds, generator=g)
    return DataLoader(ds, batch_size=t.batch_size, sampler=sampler, collate_fn=collate, num_workers=t.workers,
                      drop_last=len(ds) >= t.batch_size * run.world)


def epochs(ds, t, run: Run, collate, step: int):
    """`make_loader` batches of `ds`, epoch after epoch, from the epoch that `step` falls in."""
    epoch = step // max(1, len(ds) // (t.batch_size * run.world))
    while True:
        yield from make_loader(ds, t, run, collate, epoch)
        epoch += 1


def fit(run: Run, t, model, opt, batches, loss_fn, validate, save, step: int = 0, seconds: float = 0.0,
        val=None, max_minutes: float = 0.0, stop_at: int = 0, on_val=None) -> dict:
    """The training loop: batches from `batches` until `t.steps`, each step `loss_fn(batch) -> (loss, parts)` and
    `optimizer_step` at `lr_at`; a log row of `parts` every `t.log_every` steps; on rank 0 `validate()` every
    `t.val_every` steps (its time is not training time); `save(step, seconds, val)` every `t.ckpt_every` steps and
    at the end. SIGINT (e.g. `timeout --signal=INT`), with `max_minutes` > 0 that much training time, and with
    `stop_at` > 0 that step stop cleanly with a checkpoint (the schedule stays `t.steps` long, so a resumed run
    goes on as one that never stopped). `on_val(step, seconds, val)`, when given, sees each validation (to keep
    a best checkpoint). Returns the step, seconds and last val."""
    t0 = time.time()
    model.train()
    ended = "done"
    try:
        for batch in batches:
            if step >= t.steps:
                break
            if 0 < stop_at <= step:
                ended = "stopped"
                break
            for group in opt.param_groups:
                group["lr"] = lr_at(step, t)
            batch = to_device(batch, run.device)
            loss, parts = loss_fn(batch)
            gn = optimizer_step(opt, model, loss, t.grad_clip)
            step += 1
            now = time.time()
            seconds += now - t0
            t0 = now
            if step % t.log_every == 0 or step == 1:
                run.log({"step": step, "seconds": round(seconds, 1), "lr": lr_at(step, t), "grad_norm": gn} | parts)
            if run.main and (step % t.val_every == 0 or step == t.steps):
                val = validate()
                run.log({"step": step, "seconds": round(seconds, 1), "val": val})
                if on_val is not None:
                    on_val(step, seconds, val)
                t0 = time.time()  # validation time is not training time
            if step % t.ckpt_every == 0 or step == t.steps:
                save(step, seconds, val)
            if max_minutes > 0 and seconds >= 60 * max_minutes:
                ended = "time_limit"
                break
    except KeyboardInterrupt:
        ended = "interrupted"
    save(step, seconds, val)
    run.log({"event": ended, "step": step, "seconds": round(seconds, 1), "val": val})
    run.close()
    return {"step": step, "seconds": seconds, "val": val}


def bucket_of(faces: int) -> str:
    for lo, hi in zip(FACE_BUCKETS, FACE_BUCKETS[1:]):
        if lo <= faces < hi:
            return f"{lo}-{hi - 1}" if hi < 10**9 else f">={lo}"
    return "?"


def summarize(counts: list[tuple[int, dict]]) -> dict:
    """Micro-averaged precision/recall/F1 over meshes, in total and per face-count bucket."""
    keys = ("edge_tp", "edge_fp", "edge_fn", "face_tp", "face_fp", "face_fn")
    total = {k: sum(c[k] for _, c in counts) for k in keys}
    out = f1_from_counts(total) | {"meshes": len(counts)}
    buckets = {}
    for nf, c in counts:
        b = buckets.setdefault(bucket_of(nf), {k: 0 for k in keys} | {"meshes": 0})
        for k in keys:
            b[k] += c[k]
        b["meshes"] += 1
    order = sorted(buckets, key=lambda name: int(name.lstrip(">=").split("-")[0]))
    out["buckets"] = {name: f1_from_counts(buckets[name]) | {"meshes": buckets[name]["meshes"]} for name in order}
    return out
