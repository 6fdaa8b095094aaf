"""The "outputs:" section of every command's ``--help``: what it prints, its ``--json`` keys
with their units, and the files it writes (issue 20 item 7).

:data:`OUTPUTS` maps a command's name to its text; :func:`casvoice.cli.build_parser` puts it
in the command's epilog, before the exit statuses, and :func:`layout` wraps it when the help
is printed. A text is plain lines, one entry a line (no blank lines: the epilog's sections are
separated by them): a line starting with ``- `` is an item (an output: its name, unit in
parentheses, what it is), with ``  - `` an item within the one before, any other line a
heading or a sentence. A term marked "(glossary)" or ", glossary)" is defined under that
name in docs/glossary.md. Units: s, Hz, m, m², Pa, L/s, N/m, dB; (1) for a dimensionless
number.

Each command's code is the truth these texts follow (tests/test_cli_help_outputs.py runs the
fast commands and checks that every top-level JSON key they print is named here). Plain
strings only: building the parser must stay cheap (tests/test_startup.py).
"""

from __future__ import annotations

import textwrap

#: The heading the section starts with (and :class:`casvoice.cli._Formatter` looks for).
HEADING = "outputs:"

_GLOSSARY_NOTE = "terms marked glossary are defined under that name in docs/glossary.md"

#: Command name → its outputs text (module docstring).
OUTPUTS: dict[str, str] = {}

OUTPUTS["simulate"] = """\
printed: the run (preset, tract, scheme, step dt in s, steps, wall time in ms), then over \
the analysis window (after --skip, default the second half of the run): F0 (Hz) and the \
number of periods, the open quotient, the mean flow and its peak (L/s), the pulse skew; \
n/a where the glottis opens fewer than twice.
--json, one object:
- preset, scheme: the preset, and the time stepping: thesis scheme or accurate scheme \
(glossary)
- f0_hz (Hz): F0 by openings (glossary); null without self-oscillation
- open_quotient (1): the model's OQ (glossary): the share of the period with ΔW1 > 0
- mean_flow_lps (L/s): the mean glottal volume flow A_o v_o over whole periods
- peak_flow_lps (L/s): the mean over periods of each period's peak flow
- pulse_skew (1): pulse skew (glossary), (T_max − T1)/(T2 − T1): where the flow peak falls \
in the open phase; not the speed quotient SQ
- max_area_mm2 (mm²): the largest glottal area h ΔW1 in the window
- periods: whole periods analysed; window_s ([s, s]): the analysed span
- steps: time steps taken; duration_s (s): simulated time; dt_s (s): the step; wall_s (s): \
the simulation's wall time; compiled: whether compiled C ran; switches: the mode switches \
located (closed ↔ open); every: K of --every
- coupled presets also: feedback (feed-forward / feedback, glossary); geometry: the tract's \
name; mouth_pressure_rms_pa (Pa): the RMS mouth pressure after --skip (default: over the \
run's second half; with --every, of the kept steps); tract_basis: how the tract was stepped \
(nodal, or modal: the accurate scheme's TR-BDF2 in the tract's eigenbasis)
- out, wav, plot: the files written
files:
- --out FILE.npz: t (s), x (the state per step, in the order of state_names: w11, w12, \
w21, w22 in m, dw11 … dw22 in m/s, v_o in m/s), mode, switch_times (s), switch_to_open, \
parameters with parameter_names (SI), dt (s), every, scheme; coupled also p_c and p_mouth \
(Pa), v_mouth (m/s)
- --wav FILE.wav: the mouth pressure, 16-bit at 44.1 kHz, scaled to 0.9 of full scale (no \
absolute level), from the run's start unless --skip; with --wav-contact channel 1 is the \
folds' contact depth max(0, −ΔW1), a model-made EGG
- --plot FILE.png (.pdf, .svg): the glottis alone: positions, glottal area, flow and the \
(w11, w12) phase portrait; coupled (Fig. 4.1): glottal and mouth flow, mouth pressure, \
p_c, the spectra of the mouth pressure and the glottal flow in dB re their maximum
"""

OUTPUTS["presets"] = """\
printed: one line per preset, its name and what it is; with --show NAME every parameter \
with its value, unit and meaning, and the initial state.
--json, one object:
- presets ({name: description}): without --show
- with --show: name, description; parameters ({name: value}, SI units as --show prints \
them, e.g. k11 in N/m, p_sub in Pa, g in m; H1 and C_g derived)
- initial_state ({w11 … v_o}: m, m/s): a glottis preset's start
- coupled presets instead: geometry (the tract as casvoice geometry prints it: name, length \
in m, A_o and A_m in m², C_iner in kg/m⁴, C_VT in kg/(m² s), max_eta, max_eta_s in m); \
feedback (feed-forward / feedback, glossary); theta (1): the normalised mouth resistance; \
n_elements: FEM elements N; conventions: "spec" or "reference" (reference conventions, \
glossary)
files: none.
"""

OUTPUTS["stiffness"] = """\
printed: k1 and k2 (N/m) of the chosen branch, the natural frequencies they give (Hz), \
every real branch's k1 and k2, and the admissible l/L for f2/f1.
--json, one object:
- k1, k2 (N/m): the springs at L/2 + l and L/2 − l on the chosen --branch
- f1_hz, f2_hz (Hz): the natural frequencies recomputed from k1 and k2 (the check)
- branch: "thesis" (the smaller k1) or "other"; branches ({branch: {k1, k2}}, N/m): every \
real solution
- l_ratio (1): the spring offset l/L used; fold: 1 (lower) or 2 (upper), whose masses
- residual (1): max_j |r(2πi f_j)| / (λ_j² det M), the scaled residual of (2.23)
- admissible_l_ratio ([lo, hi], 1): the l/L at which these targets have real solutions; \
min_frequency_ratio (1): the smallest f2/f1 admissible at this l/L
files: none.
"""

OUTPUTS["modes"] = """\
printed: per fold and mode, its frequency (Hz) and shape [w_j1 at x = L, w_j2 at x = 0].
--json, one object:
- preset
- frequencies_hz ({fold1, fold2}: [mode 1, mode 2], Hz): the in-vacuo eigenfrequencies \
(no flow, no damping)
- mode_shapes ({fold: [[w_j1, w_j2] per mode]}, 1): scaled to the largest |component| = 1, \
that component positive
- nodes_x_m ({fold: [x per mode]}, m): where the mode's displacement vanishes (it may lie \
off the fold; null for a pure translation, which has no node)
- plot: the file written
files:
- --plot FILE.png (.pdf, .svg): the mode shapes (Fig. 2.3)
"""

OUTPUTS["formants"] = """\
printed: the tract (name, length L in cm, mouth condition, curved or not, elements N), then \
F1, F2, … (Hz), each with its bandwidth B (Hz) for the resistive mouth.
--json, one object:
- geometry: the tract's name; mouth: "dirichlet" (pressure release) or "resistive" (θ); \
curved: whether the curvature enters (Σ); elements: FEM elements N
- formants_hz ([Hz]): the Webster FEM's resonances, lowest first, --count of them
- bandwidths_hz ([Hz]): their −3 dB bandwidths (resistive mouth only)
files: none.
"""

OUTPUTS["geometry"] = """\
printed, and --json (one object), under the same names:
- name: the tract; length (m): along its centreline
- A_o (m²): the area at the glottis end; A_m (m²): the mouth area
- C_iner (kg/m⁴): the tract's inertance ρ ∫ ds/A, a lumped flow constant of the glottis
- C_VT (kg/(m² s)): its viscous loss 8 μ A_o ∫ ds/(A r_h²)
- max_eta (1): the largest curvature ratio η = √(A/π) |κ| (below 1); max_eta_s (m): where
- plot: the file written
files:
- --plot FILE.png (.pdf, .svg): area, hydraulic radius, curvature ratio and centreline
"""

OUTPUTS["iaif"] = """\
printed, a coupled run (no FILE.wav): each IAIF formant F_k (Hz) beside the tract's Webster \
resonance (resistive mouth) and their difference (%); the flow correlation and its delay \
(ms). A recording: the span read, voiced frames, F0 (Hz), F_k and bandwidths (Hz), the \
closures and whole pulses, each voice-quality measure's median (IQR), the EGG's line, notes.
--json of a coupled run, one object:
- preset, geometry, source ("mouth" or "radiated"), fs_hz (Hz): the analysis rate
- formants_hz, bandwidths_hz (Hz): IAIF's estimates over the run's second half
- webster_hz (Hz): the tract's first four resonances with the resistive mouth (the truth)
- flow_correlation (1): the recovered flow against the model's, both high-passed at 30 Hz, \
at the best delay in 0–2 ms, flow_delay_s (s); flow_correlation_at_zero_delay (1)
- plot: the file written
--json of FILE.wav, one object (of many files: files, one such object each, and csv):
- file, channel (a number, or "mean"), start_s, end_s (s in the file), fs_hz (Hz): the \
analysis rate
- f0_hz (Hz), formants_hz, bandwidths_hz (Hz): medians over the voiced frames; \
voiced_frames; clipped_share (0 … 1 of the samples); polarity_flipped; method: the tract \
estimate, "qcp" or "iaif"; notes
- frames ([{t_s, voiced, f0_hz}]): 40 ms frames every 10 ms, t_s (s) the frame's centre
- gci_s, goi_s ([s] from the file's start): the recovered flow's glottal closures (every \
one found) and openings (of the whole pulses)
- voice_quality ({name: median}), voice_quality_iqr ({name: IQR}): per cycle OQ (the \
detector's OQ), ClQ, SQ, NAQ, QOQ (1); per voiced frame H1H2_db (H1–H2), \
hrf_childers_db, hrf_amplitude_db (dB) (glossary); null where none
- egg: null, or the EGG's block: gci_s, goi_s (s from the file's start, EGG time); oq \
(the EGG's OQ (DECOM), glossary: median, q1, q3, per_cycle); cq (the contact quotient CQ, \
glossary: criterion, median, q1, q3); polarity; f0_hz (Hz); cycles; source; detected; \
delay_s (s: the sound's closures after the EGG's); acoustic_vs_egg (gci_error_ms and \
goi_error_ms in ms, oq_error (1), matched_cycles, egg_cycles, matched_share); notes
- out, flow_wav, plot, csv: the files written
files (a recording; of many, --out, --flow-wav and --plot name a folder: NAME.npz, \
NAME.flow.wav, NAME.png):
- --out FLOW.npz: t (s), signal, flow, flow_derivative, fs (Hz)
- --flow-wav FLOW.wav: the recovered flow, 16-bit at the analysis rate, scaled to 0.9 of \
full scale
- --csv TABLE.csv: one row per file and frame: file, frame, t_s (s), voiced (1/0), f0_hz, \
F1_hz, F2_hz, F3_hz, F4_hz (Hz), OQ, ClQ, SQ, NAQ, QOQ (1: the median over the whole pulses \
that close in the frame), H1H2_db, hrf_childers_db, hrf_amplitude_db (dB); empty where there is none
- --plot FILE.png (.pdf, .svg): a coupled run: the recovered against the model's flow (Fig. \
4.2); a recording: the sound (full scale), the flow (arbitrary units), its derivative, and \
one frame's spectrum (dB re its maximum) with the all-pole envelope
"""

OUTPUTS["pulsefit"] = """\
printed: the LF target (tp, te, ta as fractions of the open time T in ms; the opening A in \
mm), each fitted constant with its start, the rms misfit (% of the peak), the relative \
singular values, and the direction along which the fit is not unique, if so.
--json, one object:
- free: the fitted constants; parameters, start ({name: value}, SI: C_iner kg/m⁴, C_g N s, \
C_VT kg/(m² s), p_sub Pa): fitted and starting values
- rms_rel, rms_rel_start (1): the rms misfit over the target's peak, fitted and at the start
- singular_values (1): of ∂residual/∂log(constant), descending, relative to the largest; \
unique: the smallest above 1e-4; null_direction ({name: component}): its direction
- amplitude_m (m): the opening's amplitude A; open_time_s (s): the open time T
- lf ({tp, te, ta, tc}, s): the LF pulse's instants
- success: IPOPT's; plot: the file written
files:
- --plot FILE.png (.pdf, .svg): the target, fitted and starting pulses (Fig. 5.1)
"""

OUTPUTS["fit"] = """\
printed: the span and the cycles averaged; the measured F0 (Hz) and OQ against the model's, \
the shape rms (a fraction of the pulse's span), the spectrum envelope's rms (dB); each free \
quantity start → fitted with its 95 % interval and whether the data or the prior set it; \
the singular values; the check by simulation; the EGG's comparison; the verdict; the \
simulate command; notes; IPOPT's iterations and the time (s). Progress goes to stderr.
--json, one object:
- file, channel, start_s, end_s (s in the file), fs_hz (Hz), preset, method (the tract \
estimate, "qcp" or "iaif"), polarity_flipped, notes
- free ({name: fitted value}, SI: k_scale (glossary) 1, A_chink (glossary) m², …), start, \
bounds ({name: [lo, hi]})
- parameters ({field: SI}): the glottis parameters changed; simulate_args: the same as \
casvoice simulate options
- target: f0_hz (Hz), oq (the detector's OQ, glossary), cycles, period_cv (1: the periods' \
std/mean), start_s, end_s (s in the file), harmonics_db (dB re H1)
- model: f0_hz (Hz), oq (the detector's OQ of the fitted orbit), oq_event (the fits' event \
OQ, ΔW1 > ε: the model's OQ, glossary), oq_contact (ΔW1 > 0)
- closes: whether the fitted folds touch; objective: ½‖r‖² of the weighted residual
- residual: shape_rms, shape_rms_start (fractions of the pulse's span), f0_rel (1), oq (1), \
spectrum_rms_db (dB)
- spectrum: null, or target_db, model_db, start_db (harmonics 2 … K, dB re H1), rms_db, \
rms_db_start (dB), fitted, fitted_max_hz (Hz)
- identifiability: singular_values, directions, std_log and prior_std_log (of the \
log-values), interval_95 ({name: [lo, hi]}, SI), determined ({name: by the data}), \
noise_scale
- weights: the tolerances each residual term is divided by (prior_factor; spectrum in dB; \
spectrum_max_hz in Hz)
- check: null (--no-check), or the fitted parameters simulated: f0_hz (Hz), oq, \
f0_error_rel, oq_error, contact_oq, egg_oq, contact_oq_error, against ("detector" or "egg"), \
passed
- egg: null, or the EGG's block as in casvoice iaif; model_vs_egg: oq_contact, oq_event, \
egg_oq, oq_error, closes, tolerance, passed; egg_targets: oq, close_phase (a fraction of the \
period), cycles; contact_flow (1): the recovered flow's share above its floor during the \
EGG's contact
- alternative: null, or the leaky alternative (A_chink free): free, parameters, \
simulate_args, model, closes, objective, shape_rms, check, success, iterations, seconds
- success: IPOPT's; verdict: one sentence; iterations; evaluations (of the orbit); seconds \
(s); plot: the file written
files:
- --plot FILE.png (.pdf, .svg): the measured and fitted pulses, and the intervals of the \
free quantities
"""

OUTPUTS["sweep"] = """\
printed: the case, lengths, points computed now and failed; per tube its length (m), F1 \
(Hz), F0 (Hz), F0 ff (Hz: F0 without feedback), OQ, skew and regime; the range of F1 over \
which F0 is locked onto F1; notes.
--json, one object:
- case: set1 or set2 (glossary), with set, its old name, for this release; set_params \
({name: SI}): --set; mode; store: the --out path or null; computed: points computed now
- points, one per tube, by length:
  - length (m), mouth_area (m²), inlet_length (m): the tube; F1 (Hz): its first \
resonance, Dirichlet mouth; F1_resistive, B1_resistive (Hz): its frequency and bandwidth \
with the resistive mouth
  - f0_hz (Hz), over the run's second half: F0 by openings where the glottis closes every \
period, else F0 from the signal (glossary), f0_source says which; f0_feedforward_hz (Hz): \
the same glottis and tube without feedback (feed-forward / feedback, glossary), with its \
regime_feedforward and regime_feedforward_k
  - closes; min_dW1 (m); regime (periodic, periodic-no-closure, period-k, quasi-periodic, \
irregular, steady) and regime_k (the repeat k)
  - open_quotient (1, the model's OQ, glossary), pulse_skew (1, pulse skew, glossary), \
mean_flow_lps and peak_flow_lps (L/s): null without closure; periods; period_spread (1): \
the periods' std/mean
- failed ([{length, type, message}]); lock_in: null, or the longest run of tubes with F0 \
within 5 % of F1 (and nearer F1 than the F0 without feedback): F1_low, F1_high, f0_low, f0_high (Hz), points; notes
- --mode hysteresis also: forward and backward (the carried chains' points) with \
forward_failed and backward_failed; --mode carry: points is the carried chain
- plot, spectrum_plot: the files written
files:
- --out FILE.jsonl: every finished point as one JSON line (with its mouth-pressure \
spectrum_db, dB re its maximum on 0, 10, … 4000 Hz, and its end state); a rerun resumes \
from it; --mode hysteresis also OUT.forward.jsonl and OUT.backward.jsonl
- --plot FILE.png (.pdf, .svg): F0 against F1, with F0 = F1, 2F0 = F1, 3F0 = F1 (Figs. \
4.5, 4.7)
- --spectrum-plot FILE.png: the mouth-pressure spectrum (dB re its maximum) against F1 \
(Fig. 4.6)
"""

OUTPUTS["map"] = """\
printed: the model, grid, points computed now and failed; per point x and y (in their \
units), F0 (Hz), OQ, the Lyapunov exponent ± its spread (1/s) and the regime; notes.
--json, one object:
- model: case, preset, tract, glottis_only, feedback, fixed ({name: SI}), n_elements; x, y: \
the axes {name, start, stop, count, unit}; start_from; store: the --out path or null; \
computed: points computed now
- points, row by row (y outer):
  - x, y (the axes' units); regime (periodic, periodic-no-closure, period-k, \
quasi-periodic, irregular, steady, chaotic), regime_k (the repeat k), regime_signal (the \
signal's own regime)
  - f0_hz (Hz): F0 by openings where the glottis closes every period, else F0 from the \
signal (glossary), f0_source says which; orbit_period_s (s): the whole orbit's period, k/F0
  - closes; open_quotient (1, the model's OQ, glossary); min_dW1 (m); periods
  - lyapunov (1/s): the Lyapunov exponent (glossary); lyapunov_spread (1/s): its \
convergence; lyapunov_crossings; lyapunov_method: section (the glottis alone: the \
level-section map's Jacobian) or tangent (a coupled model: the flow's linearisation with \
the flow direction removed); section_level_m (m): the level section's L (glossary), null \
with tangent; lyapunov_note: why λ is missing
  - with --case: F1 (Hz) and length (m), the tube's
- failed ([{x, y, type, message}]); notes; plot: the file written
- with --curves: curves ([{type (grazing, fold, period-doubling, torus), period (the orbits' k, \
--curves-period), points: [[x, y], ...] in the axes' units, start, stops: [{direction, stopped, \
message}], marks}]) and curves_from ([one per --curves-at value: the one-parameter branch they \
start from (its period and start), its events, the curves that did not start])
files:
- --out FILE.jsonl: every finished point as one JSON line (with its end state); a rerun \
resumes from it
- --plot FILE.png (.pdf, .svg): the regimes coloured, F0 contours (Hz), failed points marked, the --curves drawn over them
"""

OUTPUTS["orbit"] = """\
printed: F0 (Hz) and the period T (ms), stable or not, Newton's steps and residual, then \
the Floquet multipliers (re, im, |λ|).
--json, one object:
- preset; f0_hz (Hz): 1/period_s; period_s (s): the orbit's period, opening to opening
- stable: whether |λ1| < 1 (Floquet multipliers, |λ1|, glossary)
- multipliers ([{re, im, abs}], 1): the Floquet multipliers by modulus, descending, the \
flow direction's ≈ 0 among them
- x0: the state at the opening (ΔW1 = ε, rising), in the order of state_names (w11 … w22 in \
m, dw11 … dw22 in m/s, v_o in m/s)
- residual (1): |P(x0) − x0| / |x0| after Newton; newton_steps; dt_s (s): the step
files: none.
"""

OUTPUTS["continue"] = """\
printed: the branch (orbits found, the section level ΔW1 = L in mm, how it stopped), then \
per orbit the parameter's value (its unit), with --case F1 (Hz), F0 (Hz), |λ1|, stability, \
regime and the event located there; then each event.
--json, one object:
- preset, or with --case case (and set, its old name, for this release); parameter; \
set_params ({name: SI}): --set; level_m (m): the level section's L (glossary)
- stopped: "range" (--to reached), "loop" (the branch closed), "ds_min" (the corrector \
failed down to the smallest step), "max_steps", "interrupted", …; message
- points: value (the parameter, SI); f0_hz (Hz: 1/T, 2/(T1 + T2) on a doubled branch); \
stable; closes (ΔW1 reaches ε); min_dW1 (m); multipliers_abs (1: the six largest |Floquet \
multipliers|, glossary); regime ("periodic", "periodic-no-closure", "period-2"); label (the \
event there, or null); with --case also length (m), F1 (Hz), periods_s (s) and branch
- events: type (fold, period-doubling, torus: glossary; grazing, glossary), value, \
converged; with --case also length (m), F1 (Hz), f0_hz (Hz), branch
- resumed: points read from --out; with --case mouth_area (m²), inlet_length (m); with \
--doubled doubled ([{from, stopped, message}]); out, plot: the files written
files:
- --out FILE.jsonl: the branch's store, every orbit appended as it is found with what a \
restart needs; a rerun resumes from it
- --plot FILE.png (.pdf, .svg): F0 and |λ1| along the branch (stable solid, unstable \
dashed, events marked); with --case in the length, F0 against F1 over the --sweep points
"""

OUTPUTS["report"] = """\
printed: per section its title and verdict (reproduced; differs, with the quantities that \
do; failed, with the reason; not compared), then the page written and the time (s). \
Progress goes to stderr.
--json, one object:
- header: machine, python, casvoice, casadi, numpy, scipy, commit, started (UTC)
- quick; seconds (s): the whole report's time
- sections: key, title, verdict, verdict_text, figures (how many), failed (the reason, or \
null), seconds (s), and rows: quantity, unit, thesis (the thesis' printed value), \
thesis_code (its Appendix A code's, run in GNU Octave), thesis_scheme and accurate \
(casvoice's, thesis scheme and accurate scheme, glossary), reference and compared (which of \
them are compared), difference (compared − reference, a fraction where relative), \
tolerance, relative, passed (all in the row's unit)
- failed ([key]): the sections that failed; out: the page
files:
- --out FILE.html: the self-contained page (figures inside), written whole at the end
"""

OUTPUTS["bench"] = """\
printed: the same numbers as tables. Timings depend on the machine and its load.
--json, one object:
- machine: cpu, cores, python, casadi, platform; dt_s (s): the step
- glottis: per engine, engine, steps, wall_s (s), us_per_step (µs), realtime_factor (1: \
simulated over wall time), speedup_vs_numpy (1); first_run_s ({label: s}): building or \
loading each engine
- coupled: rows (as glottis, with x_thesis (1): the step's cost over the thesis scheme's; \
the thesis scheme, the accurate one with its nodal and its modal tract), modal_basis_ms \
(ms: the modal tract's eigenbasis, once per tract), long_run (duration_s, wall_s in s, \
steps, peak_rss_mb in MB)
- orbits: coupled_orbit_s (s), newton_iterations, state_size, coupled_map_with_monodromy_s \
(s), glottis_branch (from_pa, to_pa in Pa, points, wall_s in s, grazing_pa in Pa), \
tube_branch (set, from_m, to_m in m, points, wall_s in s, events)
- sweep: points, workers, wall_s (s), simulation_s (s: its simulations' own wall time), \
ratio (1)
- workers: points, repeats (each time the best of them), one_process_s, two_processes_s, \
sweep_1_worker_s, sweep_2_workers_s (s), machine_speedup, sweep_speedup, share (1: the \
sweep's speedup over the machine's)
- shell (not with --no-shell): simulate (command, duration_s, shell_s, wall_s, overhead_s in \
s, ratio), floor_s (s: the interpreter's and numerical libraries' start-up), startup \
([{command, wall_s, x_floor}]), iaif and egg (command, audio_s, wall_s in s, fit, …)
- map (not with --no-shell): set 2's coupled map from the shell, grid, points, failed, \
wall_s (s), point_median_ms (ms), goal_s (s); its small corner with 1 and 2 workers \
(small_1_worker_s, small_2_workers_s in s), machine_speedup, share (1); on a dask \
LocalCluster small_dask_map_s (s: the map on the started cluster) and dask_share, \
small_dask_2_workers_s (s: dask's import and the cluster's start included) and \
dask_share_with_start (null without dask)
files: none.
"""


def layout(text: str, width: int = 78, indent: str = "") -> str:
    """The section ``text`` (its heading line, then an :data:`OUTPUTS` text) wrapped to
    ``width`` columns: headings and sentences at two spaces, items at four, items within
    them at six, their further lines two more; words are never split (a JSON key stays
    whole)."""
    lines = text.splitlines()
    out = [indent + lines[0]]
    body = lines[1:]
    if any("glossary" in line for line in body):
        body = [_GLOSSARY_NOTE] + body
    for line in body:
        depth = (len(line) - len(line.lstrip(" "))) // 2 + 1 if line.lstrip().startswith(
            "- ") else 0
        lead = indent + "  " * (depth + 1)
        out += textwrap.wrap(line.lstrip()[2:] if depth else line, max(width, 40),
                             initial_indent=lead, subsequent_indent=lead + "  ",
                             break_long_words=False, break_on_hyphens=False)
    return "\n".join(out)


def epilog(command: str) -> str | None:
    """The section of ``command`` as its epilog holds it (None: no text for it)."""
    text = OUTPUTS.get(command)
    return None if text is None else HEADING + "\n" + text.rstrip("\n")
