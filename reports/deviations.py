"""Every place where this reproduction interprets, corrects or completes the paper.

Each entry: (topic, what the paper says, what we do, why). The report lists them all.
"""

from __future__ import annotations

DEVIATIONS: tuple[tuple[str, str, str, str], ...] = (
    ("β (Eq. 30)", "β > 2, value not given.",
     "β = 2.5; β ∈ {2.2, 2.5, 3} in the sensitivity study.",
     "The paper's Table 3 omits it; 2.5 lies inside the admissible range."),
    ("γ at |e1i| = 1 (Eq. 12)",
     "γ = 0.5(η/q + q/η) + 0.5(−η/q + q/η) sign(|e1i| − 1); the note under it says "
     "γ = η/q for |e1i| ≤ 1.",
     "γ = η/q at |e1i| = 1 exactly.",
     "With sign(0) = 0 the formula gives the mean of both exponents, which neither case of "
     "the proof uses; the note is unambiguous."),
    ("Odd/even powers (Eqs. 11, 29, 30)",
     "e2^γ, e2^(γ−1), e2^(2−γ) written as plain powers.",
     "sig(e2)^γ and sig(e2)^(2−γ) (odd real powers), |e2|^(γ−1) (γ − 1 has an even "
     "numerator).",
     "η, q odd make these real for negative e2; the parity of each numerator decides."),
    ("F term (Eq. 30)", "F as printed.",
     "F derived from γΦF = dζ/dt; identical to the print with e2^(2−γ) read as sig(e2)^(2−γ). "
     "A test checks it against a numerical derivative of s.",
     "The design asks to derive every surface derivative."),
    ("sign(Φ s) (Eq. 30)", "B sign(Φ s).",
     "B sign(s)·[Φ > 0], [Φ > 0] = (γ < 1 or e2 ≠ 0); Φ itself is never formed.",
     "Φ = Γ|e2|^(γ−1) is infinite at e2 = 0 when γ < 1; the law must stay finite."),
    ("Observer discretisation (Eq. 24)", "Continuous-time observer.",
     "Explicit Euler at the communication step h = 1 ms with the torque of that step; "
     "v̂2(0) = measured dq(0), δ̂(0) = 0; Zu + A computed as the commanded nominal "
     "acceleration (no matrix inverse).",
     "The paper does not say how the observer is discretised; this is the simplest "
     "causal scheme. It leaves a chattering floor of about κ2·h/2 in δ̂."),
    ("Eq. 38, second derivative term", "2ϕ2θ2 … (ϕ2, the power-term gain).",
     "2φ2θ2 … (φ2, the linear-term gain), as the derivation of d/dt[a(e)e] gives.",
     "A typo by derivation; with Table 3's φ2 = ϕ2 = 5 both give the same numbers."),
    ("|e|^(ω−1) in Eqs. 37, 38", "Infinite at e = 0.",
     "Evaluated at max(|e|, 10⁻⁹ rad).",
     "The printed laws are undefined at e = 0; the floor changes them only for |e| < 1 nrad."),
    ("Sigmoid numerics (Eq. 38)", "E/(1 + E)² with E = exp(…).",
     "L(1 − L) with L a logistic function.",
     "Same value; no inf/inf = NaN for large |e|."),
    ("Lumped-uncertainty bound λ (Eq. 28)", "λ = max q̄i, q̄i not given for the FxDO.",
     "λ = 13, the baselines' q̄ of Table 3, used only to check κ1, κ2 (they satisfy Eq. 28 "
     "for λ < 89.5).",
     "The only bound the paper states; Remark 1 calls q̄ a bound on |δ|, while Eq. 28 needs "
     "one on |dδ/dt|."),
    ("Reference trajectory's IK branch", "Not stated.",
     "The IK branch nearest to p(0) at t = 0 (shoulder 'back', elbow up), followed "
     "continuously: p_d(0) = (−2.9105, −1.9718, −1.1606) rad, e1(0) = (1.31, 0.97, 0.66) rad. "
     "The `ik_branch` study repeats the paper case on the front/up branch.",
     "Nearest to the paper's p(0) is the only rule the paper's data suggest. It matters: on "
     "this branch q1 ≈ −π and the −2.2 q1³ term drives the joint-1 uncertainty above 13.1 "
     "rad/s², the baselines' switching gain, for part of the run."),
    ("Bound on dδ/dt (Assumption 3)", "|dδi/dt| < q̄i.",
     "Not guaranteed by this plant: the Coulomb term 0.1 sign(dq) makes δ jump at every "
     "velocity reversal, and along the ideal path |dδ/dt| reaches ~16 rad/s³ (joint 3), above "
     "λ = 13.", "Reported, not changed: the experiment is the paper's."),
    ("Robot model", "Simscape model from SOLIDWORKS (Table 2).",
     "URDF generated from Table 2: joint 1 about z at 0.25 m, joints 2, 3 about y, links "
     "along x; principal inertias about the CoM with axes parallel to the link frames; "
     "g = 9.81 m/s².",
     "Table 2 gives no frames or products of inertia; the design fixes these kinematics."),
    ("Disturbance", "f_r + τ_d per joint (Section 4), including a q³ term.",
     "Exactly as printed, sign(0) = 0, evaluated at every plant substep; applied as "
     "τ − (f_r + τ_d).", "—"),
    ("Nominal model", "ΔM = 0.2 M, ΔC = 0.2 C, ΔG = 0.2 G.",
     "M̂ = (1 − s)M, Ĉ = (1 − s)C, Ĝ = (1 − s)G with s = 0.2 (and 0 … 0.4 in the study).",
     "M = M̂ + ΔM with ΔM = sM."),
    ("Initial velocity", "Not stated.", "ṗ(0) = 0.", "The arm starts at rest."),
    ("Solver", "Simulink/Simscape, solver and step not stated.",
     "PyBullet, semi-implicit Euler at 0.1 ms (10 substeps per 1 ms control step); the RK4 "
     "reference plant checks it: Table 4 metrics agree within 1.1 % for the baselines and "
     "for the proposed law with the paper's gains, within 5 % for the ~1e-5 residuals of "
     "the proposed law with equal gain, which RK4 itself reproduces only to 4.5 % when its "
     "own step is halved or doubled (the test allows 10 % + 1e-6).",
     "The design's plant; a sampled controller at 1 ms is what an FMU runs."),
    ("Table 4 e_x of the baselines", "0.6241 and 0.6240 m.",
     "Reported as computed.",
     "A 0.62 m error along x is incompatible with the same runs' sub-millimetre e_y, e_z and "
     "sub-milliradian joint errors; the printed values cannot be right."),
    ("equal-gain set", "Not in the paper.",
     "The proposed law's B = 13.1, the baselines' q̄ + B.",
     "The paper compares laws at switching gains 0.1 vs 13.1; this separates the effect "
     "of the gain from that of the law."),
    ("Friction and external torque on another arm",
     "f_r + τ_d defined for the three joints of Table 2's arm (Section 4).",
     "On the Table 2 arm exactly the paper's. On any other arm (a generated arm<N>, a URDF "
     "arm) none by default; on request (`disturbance_model: paper`) joint i takes the "
     "paper's joint (i mod 3) coefficients, or the coefficients given per joint.",
     "Not in the paper. Its coefficients are sized for 15–34 kg links; on the generated "
     "six-joint arm's 1.6–4 kg links (roll joints of ~3e-3 kg m²) they are far beyond every "
     "law's switching gain: all six law × set runs diverged within 0.6–3.1 s on both plants."),
    ("The disturbance's coefficients and the circle as options",
     "One disturbance and one circle (Section 4).",
     "Scenario fields, `fxsmc run` options and config keys for each coefficient, τ_d's "
     "frequency and phase, and the circle's centre, radius, angular speed and drift; absent, "
     "they are the paper's values.",
     "Not in the paper; without them every run is the paper's, bit for bit."),
    ("Robustness over many robots (Monte Carlo)",
     "Robustness to model uncertainty, shown on one case (nominal model = 0.8 × true).",
     "A study over sampled true robots: each link's mass, CoM and second moments of mass, a "
     "tool payload, friction and external-torque factors, the external torque's phase and the "
     "initial error, drawn uniformly from configured ranges (seeded, sample i a pure function "
     "of (seed, i)); the controllers keep Table 2 × (1 − s). A verdict with its stated rule.",
     "Not in the paper; the ranges are our choice and are listed in the config. Second moments "
     "are perturbed rather than principal moments so that every draw is a physical inertia; "
     "the external torque keeps one phase for all joints, as in the paper's sin(10t − 20)."),
    ("Computed-torque control (CTC), a fourth law", "Not in the paper.",
     "The classical reference: τ = M̂(ddq_d − K_d ė − K_p e) + Ĉq̇ + Ĝ with the same nominal "
     "model Table 2 × (1 − s), e = q − q_d, so that the nominal plant's error obeys "
     "ë + K_d ė + K_p e = 0; no state, no switching term. Its rows are marked "
     "“not in the paper” in Table 4.",
     "Every robotics course's answer to the question the paper raises; it shows what the "
     "sliding-mode terms add over exact-model feedback linearisation under a 20 % model error."),
    ("CTC's two parameter sets", "Not in the paper.",
     "Critically damped, K_p = ω², K_d = 2ω. Under the set names every study uses: `paper` = "
     "ω = 16 rad/s, matched to the baselines' convergence in the paper case (the nominal "
     "error (e0 + (ė0 + ω e0)t)e^(−ωt) from the paper's initial error enters |e| ≤ 1e-3 rad on "
     "its slowest joint at 0.590 s, the mean of the baselines' measured settling times of "
     "joints 2 and 3, 0.552 … 0.626 s; joint 1 never settles under the disturbance; "
     "ω = 16.15 exactly, rounded); `equal-gain` = ω = 8 rad/s, matched to the baselines' "
     "peak torque (CTC's largest |τ| at t = 0 in the paper case equals the baselines' "
     "1424 N m, which both reach at t = 0; ω = 8.07 exactly, rounded).",
     "A stated rule instead of a hand-tuned gain: one set as fast as the baselines, one with "
     "the same peak effort."),
    ("Implementation effects (the `implementation` study)",
     "An ideal loop: exact q and dq, no latency, h = 1 ms; nothing on sampling, delay, noise "
     "or encoders.",
     "One effect at a time around the paper case, for the three laws with the paper's set "
     "and FxNTSMC with the equal-gain set (the baselines' equal-gain set is their paper "
     "set): h ∈ {0.5, 1, 2, 5} ms with the plant's substep held at 0.1 ms; a measurement-to-"
     "torque delay d ∈ {0, 1, 2, 5} steps (zero torque until the first measurement reaches "
     "the plant); white Gaussian noise (σ_q, σ_dq) ∈ {0, (1e-5, 1e-3), (1e-4, 1e-2), "
     "(1e-3, 1e-1)} rad, rad/s from seed 0; an encoder of N ∈ {none, 2^20, 2^16, 2^12} "
     "counts per revolution, dq from the backward difference of the quantised q. The "
     "centre (h = 1 ms, no effect) is the paper case's own run, shared by every axis, not "
     "a run per axis.",
     "Not in the paper; the values are the project's choice (its issue 23), not tuned to "
     "any result. They span what an industrial arm's controller meets (1–5 ms "
     "loops, a few steps of bus latency, encoders of 12 to 20 bits); the noise levels are "
     "decades around a good encoder's resolution (2π/2^20 ≈ 6e-6 rad). One axis at a time "
     "shows each effect alone; their combinations are left out (4 × 13 runs instead of "
     "4 × 256)."),
    ("Verdicts under implementation effects",
     "Robustness and reduced chattering are claimed for the ideal loop only.",
     "Per law, set and effect, two verdicts with stated rules (reports/implementation.py): "
     "robustness holds if every run on the axis completes with a worst-joint RMSE ≤ 1e-3 rad "
     "(the convergence verdict's settling band), partly if all complete, not if one stops; "
     "chattering, for FxNTSMC, the paper-case rule (below 10 % of the better baseline's "
     "index) at every value of the axis, partly below 100 %; for a baseline, whose chattering "
     "the paper does not claim to reduce, the growth of its own index over its centre value "
     "(holds ≤ 2×, partly ≤ 10×).",
     "The paper states no rule; these reuse the rules of the paper-case verdicts where one "
     "exists. The chattering index (total variation of τ per second) is measured at each "
     "run's own h: a switching torque flips at most once per step, so a longer h lowers "
     "its ceiling; that is part of the effect, not corrected."),
    ("The FMI system with an encoder over 20 s",
     "Not in the paper (the issue asks the system FMU to reproduce our master to 2 % with "
     "every effect on).",
     "With noise and delay the system FMU equals our master to 5e-5 over 20 s; with a "
     "2^16-count encoder it agrees to 0.1 % over 2 s but differs by up to 6.9 % (chattering, "
     "joint 1) over 20 s. The tests hold 2 % over 2 s with every effect on and over 20 s "
     "for noise and delay; the tolerance is not widened for the encoder.",
     "The Plant FMU and our master's plant differ by about 1e-14 rad; the switching law "
     "amplifies that until one encoder count falls on the other side of a step (step 5538), "
     "and the runs part. Our own master started 1e-13 rad away moves by up to 9.4 %: the "
     "sensitivity is the encoder's, not an error of the system (fmus/README.md)."),
)
