#!/usr/bin/env python3
"""An independent implementation of the grid world's rules (docs/policy.md, after the paper's
reference environment), in plain Python, written from the rules and not from the Rust code.

    gridworld.py replay FILE...  the same JSON output as `acoustobots gridworld replay FILE --json`,
                                 one line per file
    gridworld.py random N SEED   N random episodes as replay files (JSON lines) on the paper map
    gridworld.py bench STEPS     joint steps per second of this implementation (one core)
"""
import json
import math
import os
import random
import sys
import time

MOVES = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1), (0, 0)]
HERE = os.path.dirname(os.path.abspath(__file__))
PAPER = os.path.join(HERE, "..", "..", "assets", "paper_grid_40x40.txt")
CANDIDATES = [(16, 37), (31, 30), (24, 19), (20, 19), (19, 3)]


def load_map(spec, base):
    path = PAPER if spec == "paper-40x40" else os.path.join(base, spec)
    lines = [l for l in open(path).read().splitlines() if l.strip()]
    g = len(lines)
    return [[ch == "#" for ch in line[:g]] for line in lines]


_EDT = {}


def distance_transform(grid):
    """Euclidean distance from every cell to the nearest obstacle cell, by brute force (once a map)."""
    key = tuple(map(tuple, grid))
    if key not in _EDT:
        h, w = len(grid), len(grid[0])
        obstacles = [(x, y) for y in range(h) for x in range(w) if grid[y][x]]
        _EDT[key] = {
            (x, y): min((math.hypot(ox - x, oy - y) for ox, oy in obstacles), default=math.inf)
            for y in range(h)
            for x in range(w)
        }
    return _EDT[key]


class World:
    def __init__(self, grid, goal, starts, max_steps=100, r=3):
        self.grid, self.h, self.w = grid, len(grid), len(grid[0])
        self.g = max(self.w, self.h)
        self.goal, self.pos = tuple(goal), [tuple(s) for s in starts]
        self.done = [False] * len(starts)
        self.t, self.max_steps, self.r = 0, max_steps, r
        self.edt = distance_transform(grid)

    def blocked(self, x, y):
        return 0 <= x < self.w and 0 <= y < self.h and self.grid[y][x]

    def dist(self, p):
        return math.hypot(p[0] - self.goal[0], p[1] - self.goal[1])

    def obs(self, i):
        (x, y), g = self.pos[i], self.g
        o = [x / g, y / g]
        for j, (ox, oy) in enumerate(self.pos):
            if j != i:
                o += [(ox - x) / g, (oy - y) / g]
        o += [(self.goal[0] - x) / g, (self.goal[1] - y) / g]
        for dy in range(-self.r, self.r + 1):
            for dx in range(-self.r, self.r + 1):
                o.append(1.0 if self.blocked(x + dx, y + dy) else 0.0)
        return o

    def step(self, actions):
        n = len(self.pos)
        rewards, moving = [0.0] * n, [False] * n
        now_done = list(self.done)
        for i, a in enumerate(actions):
            if self.done[i]:
                continue
            before = self.pos[i]
            prev = self.dist(before)
            dx, dy = MOVES[a]
            nx = min(max(before[0] + dx, 0), self.w - 1)
            ny = min(max(before[1] + dy, 0), self.h - 1)
            if not self.grid[ny][nx]:
                self.pos[i] = (nx, ny)
            r = 0.0
            d = self.edt[self.pos[i]]
            if d < 2:
                r += -0.5 * (1 - d / 2)
            new = self.dist(self.pos[i])
            if new < 1.5:
                r += 20
                now_done[i] = True
            else:
                moving[i] = True
                r += 2 * (prev - new) - 0.02
                if self.pos[i] == before:
                    r -= 0.05
            rewards[i] = r
        for i in range(n):
            for j in range(i + 1, n):
                if moving[i] and moving[j] and self.pos[i] == self.pos[j]:
                    rewards[i] -= 2
                    rewards[j] -= 2
        success = all(now_done)
        if success:
            rewards = [r + 10 for r in rewards]
        self.done = now_done
        self.t += 1
        limit = self.t >= self.max_steps and not success
        truncated = [limit and not d for d in now_done]
        return rewards, list(now_done), truncated, [self.obs(i) for i in range(n)]


def replay(path):
    spec = json.load(open(path))
    world = World(load_map(spec["map"], os.path.dirname(path)), spec["goal"], spec["starts"])
    steps = []
    for actions in spec["actions"]:
        r, term, trunc, obs = world.step(actions)
        steps.append({"rewards": r, "terminated": term, "truncated": trunc, "observations": obs})
        if all(a or b for a, b in zip(term, trunc)):
            break
    return {"steps": steps}


def random_episodes(n, seed):
    """Random episodes, cut where they end; half the moves head for the goal, so that agents
    finish, collide and wait for each other as well as bump into walls."""
    grid = load_map("paper-40x40", HERE)
    rng = random.Random(seed)
    for _ in range(n):
        goal, a, b = rng.sample(CANDIDATES, 3)
        world, actions = World(grid, goal, [a, b]), []
        while True:
            step = []
            for (x, y) in world.pos:
                if rng.random() < 0.5:
                    best = min(range(9), key=lambda k: math.hypot(x + MOVES[k][0] - goal[0], y + MOVES[k][1] - goal[1]))
                    step.append(best)
                else:
                    step.append(rng.randrange(9))
            actions.append(step)
            _, term, trunc, _ = world.step(step)
            if all(p or q for p, q in zip(term, trunc)):
                break
        yield {"map": "paper-40x40", "goal": goal, "starts": [a, b], "actions": actions}


def bench(steps):
    grid = load_map("paper-40x40", HERE)
    rng = random.Random(0)
    world, t0, done = None, time.perf_counter(), 0
    while done < steps:
        if world is None or world.t >= 100 or all(world.done):
            goal, a, b = rng.sample(CANDIDATES, 3)
            world = World(grid, goal, [a, b]) if world is None else world
            world.goal, world.pos, world.done, world.t = goal, [a, b], [False, False], 0
        world.step([rng.randrange(9), rng.randrange(9)])
        done += 1
    dt = time.perf_counter() - t0
    print(json.dumps({"steps": steps, "seconds": dt, "steps_per_second": steps / dt}))


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "replay":
        for path in sys.argv[2:]:
            print(json.dumps(replay(path)))
    elif cmd == "random":
        for ep in random_episodes(int(sys.argv[2]), int(sys.argv[3])):
            print(json.dumps(ep))
    elif cmd == "bench":
        bench(int(sys.argv[2]))
