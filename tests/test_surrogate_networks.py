"""Stacked networks: the paper's architecture, independence, zero networks, batched L-BFGS."""

import copy

import torch

from rotorwind.surrogate.networks import StackedMLP, raw_forward
from rotorwind.surrogate.optim import BatchedLBFGS


def nets(n=4, seed=0):
    return StackedMLP(n, (20, 20), generator=torch.Generator().manual_seed(seed))


def test_architecture_is_2_20_20_1_tanh():
    net = nets()
    shapes = [tuple(p.shape[1:]) for p in net.parameters()]
    assert shapes == [(2, 20), (1, 20), (20, 20), (1, 20), (20, 1), (1, 1)]
    assert net.n_params_per_net == 2 * 20 + 20 + 20 * 20 + 20 + 20 + 1
    # one network by hand: linear inputs, tanh, tanh, linear output
    x = torch.rand(1, 7, 2, dtype=torch.float64) * 2 - 1
    w, b = [p[0] for p in net.weights], [p[0] for p in net.biases]
    h = torch.tanh(torch.tanh(x[0] @ w[0] + b[0]) @ w[1] + b[1])
    assert torch.allclose(net.raw(x.expand(4, -1, -1))[0], (h @ w[2] + b[2])[:, 0], atol=1e-14)


def test_no_weight_is_shared():
    net = nets()
    x = torch.rand(4, 50, 2, dtype=torch.float64)
    before = net(x).detach()
    with torch.no_grad():
        net.weights[1][2] += 0.1
    after = net(x).detach()
    changed = (after != before).any(1)
    assert changed.tolist() == [False, False, True, False]
    # the gradient of network 1's output reaches network 1's parameters only
    net(x)[1].sum().backward()
    for p in net.parameters():
        g = p.grad.reshape(4, -1).abs().sum(1)
        assert g[1] > 0 and float(g[[0, 2, 3]].sum()) == 0.0


def test_normalisation_maps_the_box_and_rescales():
    net = nets(2)
    net.set_normalization(
        torch.tensor([[-2.0, 0.0], [-1.0, 0.0]]),
        torch.tensor([[2.0, 4.0], [1.0, 1.0]]),
        torch.tensor([3.0, 0.0]),
        torch.tensor([2.0, 0.5]),
    )
    x = torch.tensor([[[0.0, 2.0]], [[1.0, 1.0]]], dtype=torch.float64)
    xn = torch.tensor([[[0.0, 0.0]], [[1.0, 1.0]]], dtype=torch.float64)
    z = raw_forward(xn, list(net.weights), list(net.biases))
    expected = torch.stack([3.0 + 2.0 * z[0], 0.5 * z[1]])
    assert torch.allclose(net(x), expected, rtol=0, atol=1e-15)


def test_zero_network_returns_exactly_zero_with_zero_gradient():
    net = nets(2)
    net.set_normalization(
        torch.full((2, 2), -1.0), torch.full((2, 2), 1.0), torch.zeros(2), torch.tensor([1.0, 0.0])
    )
    x = (torch.rand(2, 100, 2, dtype=torch.float64) * 2 - 1).requires_grad_()
    y = net(x)
    assert bool((y[1] == 0).all())
    (g,) = torch.autograd.grad(y[1].sum(), x)
    assert bool((g == 0).all())


def _fit_problem(n_nets, seed=0):
    gen = torch.Generator().manual_seed(seed)
    x = torch.rand(n_nets, 200, 2, generator=gen, dtype=torch.float64) * 2 - 1
    z = torch.sin(2 * x[..., 0]) * torch.cos(x[..., 1] * (1 + torch.arange(n_nets)[:, None]))
    return x, z


def _run(net, x, z, steps):
    opt = BatchedLBFGS(net.parameters(), history_size=10)

    def closure():
        loss = ((net.raw(x) - z) ** 2).mean(1)
        loss.sum().backward()
        return loss

    out = [opt.step(closure) for _ in range(steps)]
    return torch.stack(out)


def test_batched_lbfgs_trains_each_network_as_if_alone():
    x, z = _fit_problem(3)
    stacked = nets(3, seed=1)
    alone = [StackedMLP(1, (20, 20)) for _ in range(3)]
    theta = stacked.flat_parameters()
    for i, a in enumerate(alone):
        a.load_flat_parameters(theta[i : i + 1])
    hist = _run(stacked, x, z, 25)
    assert bool((hist[-1] < 0.2 * hist[0]).all())  # every network learns
    for i, a in enumerate(alone):
        hist_i = _run(a, x[i : i + 1], z[i : i + 1], 25)
        assert torch.allclose(hist[:, i], hist_i[:, 0], rtol=1e-9, atol=1e-14)
        assert torch.allclose(
            stacked.flat_parameters()[i], a.flat_parameters()[0], rtol=1e-7, atol=1e-10
        )


def test_batched_lbfgs_state_round_trips():
    x, z = _fit_problem(2)
    a, b = nets(2, seed=3), nets(2, seed=3)
    opt_a = BatchedLBFGS(a.parameters(), history_size=5)

    def closure_for(net):
        def closure():
            loss = ((net.raw(x) - z) ** 2).mean(1)
            loss.sum().backward()
            return loss

        return closure

    for _ in range(6):
        opt_a.step(closure_for(a))
    b.load_state_dict(a.state_dict())
    opt_b = BatchedLBFGS(b.parameters(), history_size=5)
    opt_b.load_state_dict(copy.deepcopy(opt_a.state_dict()))  # as if read from a file
    for _ in range(4):
        la, lb = opt_a.step(closure_for(a)), opt_b.step(closure_for(b))
    assert torch.equal(la, lb)


def test_jacobian_and_gauss_newton_match_autograd():
    net = nets(3, seed=5)
    idx = torch.tensor([0, 2])
    x = torch.rand(3, 40, 2, dtype=torch.float64) * 2 - 1
    z, J = net.jacobian(x[idx], idx)
    assert torch.equal(z, net.raw(x[idx], idx))
    for k, i in enumerate(idx.tolist()):
        for s in (0, 17, 39):
            net.zero_grad()
            net.raw(x[i : i + 1], torch.tensor([i]))[0, s].backward()
            g = torch.cat([p.grad[i].reshape(-1) for p in net.parameters()])
            assert torch.allclose(g, J[k, s], rtol=0, atol=1e-13)
    target = torch.rand(2, 40, dtype=torch.float64)
    for p in (2, 4):
        A, b, loss = net.gauss_newton(x[idx], target, p, idx, chunk=15)
        e = z - target
        w = e.abs() ** (p - 2)
        assert torch.allclose(A, (p - 1) * torch.einsum("mn,mni,mnj->mij", w, J, J), atol=1e-12)
        assert torch.allclose(b, torch.einsum("mn,mni->mi", w * e, J), atol=1e-13)
        assert torch.allclose(loss, (e.abs() ** p).mean(1), rtol=1e-14)


def test_levenberg_marquardt_converges_per_network():
    from rotorwind.surrogate.optim import BatchedLevenbergMarquardt

    x, z = _fit_problem(2)
    net = nets(2, seed=2)
    opt = BatchedLevenbergMarquardt(net.parameters(), damping=1e-2)

    def losses():
        with torch.no_grad():
            return ((net.raw(x) - z) ** 4).mean(1)

    start = losses()
    for _ in range(15):
        opt.step(losses, normal_equations=lambda: net.gauss_newton(x, z, 4))
    assert bool((losses() < 1e-2 * start).all())
