"""One TD3 update of navjax's CNN networks in PyTorch (CPU), the baseline `train_throughput.py --cnn`
runs beside its JAX numbers; needs torch (the `bench` extra), so it runs in its own interpreter:

    python benchmarks/torch_cnn_update.py --channels 8 16 16 --features 64 --batch-size 256 --repeats 7

The networks are navjax's (`navjax.agents.networks`, TD3Config defaults): the actor and each of the
two critics read the 40 x 40 x 3 grid through their own CNN (3 x 3 stride-2 convolutions with
`SAME` padding, ReLU, a dense layer of `--features`), concatenated with the 4 other observation
entries (and the action, for a critic), then MLPs (128, 128) and (256, 256); with
`--shared-critic-encoder` the two critics read one CNN (`critic_encoder="shared"`). The update is
TD3's: target-policy smoothing, clipped double-Q target, both critics' MSE loss, Adam, the actor
and Polyak targets every second update. The same savings as navjax's are taken: the first
convolution convolves the grid's two fixed channels (cell distance and angle, the same in every
observation) once per batch (`--no-fixed-channels` turns that off), and the actor's backward pass
computes the actor's gradients only. It prints one JSON line: the median ms per update (each
timed call is two updates, so the delayed actor step is averaged) and a 256^3 matmul rate.
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time

import torch
import torch.nn.functional as F
from torch import nn

GRID, CELLS, REST, ACTION = 4800, 40, 4, 2


def same_pad(x):
    h = x.shape[-1]
    pad = max(2 * (-(-h // 2) - 1) + 3 - h, 0)  # XLA's SAME: the extra row / column at the end
    return F.pad(x, (pad // 2, pad - pad // 2, pad // 2, pad - pad // 2))


class Encoder(nn.Module):
    def __init__(self, channels, features, fixed_channels):
        super().__init__()
        self.fixed_channels = fixed_channels
        sizes, self.convs, size = [3, *channels], nn.ModuleList(), CELLS
        for cin, cout in zip(sizes[:-1], sizes[1:]):
            self.convs.append(nn.Conv2d(cin, cout, 3, stride=2))
            size = -(-size // 2)
        self.dense = nn.Linear(channels[-1] * size * size, features)

    def forward(self, obs):
        x = obs[:, :GRID].reshape(-1, CELLS, CELLS, 3).permute(0, 3, 1, 2)  # HWC -> NCHW
        for i, conv in enumerate(self.convs):
            x = same_pad(x)
            if i == 0 and self.fixed_channels:  # channels 1, 2 are the same in every image: once per batch
                y = F.conv2d(x[:, :1], conv.weight[:, :1], conv.bias, stride=2)
                x = F.relu(y + F.conv2d(x[:1, 1:], conv.weight[:, 1:], None, stride=2))
            else:
                x = F.relu(conv(x))
        return torch.cat([F.relu(self.dense(x.flatten(1))), obs[:, GRID:]], dim=1)


def mlp(sizes):
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


class Actor(nn.Module):
    def __init__(self, channels, features, fixed_channels):
        super().__init__()
        self.encoder = Encoder(channels, features, fixed_channels)
        self.mlp = mlp([features + REST, 128, 128, ACTION])

    def forward(self, obs):
        return torch.tanh(self.mlp(self.encoder(obs)))


class Critics(nn.Module):
    """Two Q heads, each with its own encoder or both on one."""

    def __init__(self, channels, features, fixed_channels, shared):
        super().__init__()
        self.encoders = nn.ModuleList([Encoder(channels, features, fixed_channels) for _ in range(1 if shared else 2)])
        self.heads = nn.ModuleList([mlp([features + REST + ACTION, 256, 256, 1]) for _ in range(2)])

    def forward(self, obs, action, heads=2):
        features = [e(obs) for e in self.encoders[:heads]]
        return [h(torch.cat([features[min(i, len(features) - 1)], action], dim=1))[:, 0]
                for i, h in enumerate(self.heads[:heads])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--channels", nargs="+", type=int, default=[8, 16, 16])
    parser.add_argument("--features", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--shared-critic-encoder", action="store_true", help="one CNN for both critics")
    parser.add_argument("--no-fixed-channels", action="store_true",
                        help="convolve the fixed channels of every image, not once per batch")
    args = parser.parse_args()
    fixed = not args.no_fixed_channels
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    actor = Actor(args.channels, args.features, fixed)
    critics = Critics(args.channels, args.features, fixed, args.shared_critic_encoder)
    target_actor, target_critics = copy.deepcopy(actor), copy.deepcopy(critics)
    actor_opt, critic_opt = torch.optim.Adam(actor.parameters(), 1e-3), torch.optim.Adam(critics.parameters(), 1e-3)
    b = args.batch_size
    obs, next_obs = torch.rand(b, GRID + REST), torch.rand(b, GRID + REST)
    action, reward, discount = torch.zeros(b, ACTION), torch.zeros(b), torch.ones(b)
    step = [0]

    def update():
        with torch.no_grad():
            noise = (0.2 * torch.randn(b, ACTION)).clamp(-0.5, 0.5)
            next_action = (target_actor(next_obs) + noise).clamp(-1.0, 1.0)
            next_q = torch.minimum(*target_critics(next_obs, next_action))
            target = reward + 0.99 * discount * next_q
        loss = sum(F.mse_loss(q, target) for q in critics(obs, action))
        critic_opt.zero_grad()
        loss.backward()
        critic_opt.step()
        if step[0] % 2 == 0:
            actor_loss = -critics(obs, actor(obs), heads=1)[0].mean()
            actor_opt.zero_grad()
            actor_loss.backward(inputs=list(actor.parameters()))  # no gradients for the critics
            actor_opt.step()
            with torch.no_grad():
                for net, tgt in ((actor, target_actor), (critics, target_critics)):
                    for p, q in zip(net.parameters(), tgt.parameters()):
                        q.mul_(0.995).add_(0.005 * p)
        step[0] += 1

    update(), update()  # warm-up
    times = []
    for _ in range(args.repeats):
        tick = time.perf_counter()
        update(), update()
        times.append((time.perf_counter() - tick) / 2)
    x, w = torch.randn(256, 256), torch.linalg.qr(torch.randn(256, 256))[0]
    matmul = []
    for _ in range(args.repeats):
        tick = time.perf_counter()
        y = x
        for _ in range(100):
            y = y @ w
        matmul.append(time.perf_counter() - tick)
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(),
                      "shared_critic_encoder": args.shared_critic_encoder, "fixed_channels": fixed,
                      "ms_per_update": 1e3 * statistics.median(times), "ms_per_update_min": 1e3 * min(times),
                      "update_times_s": times,
                      "matmul_flops_per_s": 2 * 256 ** 3 * 100 / statistics.median(matmul)}))


if __name__ == "__main__":
    main()
