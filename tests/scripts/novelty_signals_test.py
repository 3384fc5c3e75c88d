#!/usr/bin/env python3
"""scripts/novelty_signals.py on a study folder whose AUROCs are known by construction."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "scripts",
                      "novelty_signals.py")


def row(label, entropy, terrain, feature, novelty):
    return {"label": label, "p_rock": 0.5, "p_sand": 0.5, "predictive_entropy_nats": entropy,
            "mutual_information_nats": entropy / 2, "terrain_density_nll": terrain,
            "feature_density_nll": feature, "novelty_score": novelty}


def run_on(test, study, case, rows):
    """Writes `rows` as the case's predictions, runs the script; returns its stdout and figures."""
    with open(os.path.join(case, "predictions.jsonl"), "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    out = os.path.join(study, "figures.json")
    done = subprocess.run([sys.executable, SCRIPT, study, "--json", out],
                          capture_output=True, text=True)
    test.assertEqual(done.returncode, 0, done.stderr)
    return done.stdout, json.load(open(out))[os.path.basename(case)]


class NoveltySignals(unittest.TestCase):
    def test_each_signal_ranks_unseen_windows_as_built(self):
        with tempfile.TemporaryDirectory() as study:
            case = os.path.join(study, "novel", "ensemble-3", "gravel")
            os.makedirs(case)
            # Known windows: entropy and terrain 0..3; unseen: entropy above every known one,
            # terrain below every one, feature tied with the known, novelty half above.
            rows = [row("rock" if i % 2 else "sand", i, i, 1.0, i) for i in range(4)]
            rows += [row("gravel", 10 + i, -1 - i, 1.0, 1.5 + 2 * i) for i in range(2)]
            stdout, figures = run_on(self, study, case, rows)
            self.assertIn("| entropy | 1.000 |", stdout)
            self.assertEqual(figures["unseen_windows"], 2)
            self.assertAlmostEqual(figures["entropy"], 1.0)
            self.assertAlmostEqual(figures["terrain density"], 0.0)
            self.assertAlmostEqual(figures["feature density"], 0.5)  # all ties
            # novelty 1.5 beats 0, 1 (2 of 4) and 3.5 beats all 4: (2 + 4) / 8.
            self.assertAlmostEqual(figures["novelty score"], 0.75)
            # The largest rank follows the entropy, which sets every unseen window above.
            self.assertAlmostEqual(figures["largest rank, test-referenced"], 1.0)
            # Fisher's sum: an unseen window's entropy rank of 1 (capped at 1 - 0.5 / 4) gives
            # -log(0.125) = 2.08 and its terrain nothing, but known window 3 ranks 0.75 on both
            # (2 x -log(0.25) = 2.77) and beats them; windows 0-2 sum less: (3 + 3) / 8.
            self.assertAlmostEqual(figures["Fisher, test-referenced"], 0.75)
            self.assertNotIn("waveform residual", figures)  # an older bundle's rows lack it

    def test_the_bundles_rules_are_recomputed_from_its_own_quantiles(self):
        with tempfile.TemporaryDirectory() as study:
            case = os.path.join(study, "novel", "ensemble-3", "CONCRETE")
            os.makedirs(os.path.join(case, "model"))
            # Knots [0, 1]: a score in [0, 1) is its own share among validation windows.
            with open(os.path.join(case, "model", "bundle.yaml"), "w") as f:
                f.write("novelty:\n  threshold: 1\n  combine: fisher\n")
                for key in ("entropy", "density", "feature", "waveform"):
                    f.write(f"  {key}_quantiles: [0, 1]\n")
            signals = [("sand", 0.9, 0.0, 0.0), ("sand", 0.5, 0.5, 0.0), ("CONCRETE", 0.6, 0.6, 0.6)]
            rows = [dict(row(label, h, t, f, 0.0), waveform_residual=0.0)
                    for label, h, t, f in signals]
            # Validation rows: every signal 0 .. 1 evenly for windows predicted as sand; rock's
            # the same but for a terrain density of 10 .. 11. Every test window reads as sand.
            grid = [i / 100 for i in range(101)]
            validation = [dict(row("sand", v, v, v, 0.0), waveform_residual=v, predicted="sand")
                          for v in grid]
            validation += [dict(row("rock", v, 10 + v, v, 0.0), waveform_residual=v,
                                predicted="rock") for v in grid]
            with open(os.path.join(case, "validation.jsonl"), "w") as f:
                f.writelines(json.dumps(r) + "\n" for r in validation)
            rows = [dict(r, predicted="sand") for r in rows]
            _, figures = run_on(self, study, case, rows)
            # Ranked among sand's windows, the terrain density gives the bundle's shares, and
            # Fisher ranks the unseen window first as above; ranked among all, rock's 10 .. 11
            # halve the terrain's shares, and known window 0 (entropy 0.9: 2.30) beats the unseen
            # one (0.92 + 0.36 + 0.92 = 2.19).
            self.assertAlmostEqual(
                figures["Fisher, validation rows, densities and waveform per class"], 1.0)
            self.assertAlmostEqual(figures["Fisher, validation rows, waveform per class"], 0.5)
            # The largest share: the unseen 0.6 beats the known 0.5, not the known 0.9.
            self.assertAlmostEqual(figures["largest share, all four signals"], 0.5)
            # Fisher: 3 x -log(0.4) = 2.75 beats -log(0.1) = 2.30 and 2 x -log(0.5) = 1.39.
            self.assertAlmostEqual(figures["Fisher, all four signals"], 1.0)
            self.assertAlmostEqual(figures["Fisher, entropy + two densities"], 1.0)
            self.assertAlmostEqual(figures["waveform residual"], 0.5)  # all ties

    def test_the_waveforms_per_class_quantiles_are_read_as_the_bundle_writes_them(self):
        sys.path.insert(0, os.path.dirname(SCRIPT))
        import novelty_signals as ns
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, "bundle.yaml")
            with open(path, "w") as f:  # yaml-cpp's layout: a block sequence of flow sequences
                f.write("novelty:\n  threshold: 3\n  waveform_quantiles: [0, 10]\n"
                        "  waveform_file: waveform_model.txt\n  waveform_class_quantiles:\n"
                        "    - [0, 1]\n    - []\nprovenance:\n  seed: 1\n")
            q = ns.bundle_quantiles(path)
        self.assertEqual(q["waveform_class_quantiles"], [[0.0, 1.0], []])
        classes = ["rock", "sand"]
        # rock has its own quantiles: 0.5 is its median; sand has none: 0.5 of the pooled 0-10.
        self.assertAlmostEqual(ns.waveform_share(
            q, {"predicted": "rock", "waveform_residual": 0.5}, classes), 0.5)
        self.assertAlmostEqual(ns.waveform_share(
            q, {"predicted": "sand", "waveform_residual": 0.5}, classes), 0.05)

    def test_a_folder_without_predictions_is_a_clear_error(self):
        with tempfile.TemporaryDirectory() as study:
            done = subprocess.run([sys.executable, SCRIPT, study], capture_output=True, text=True)
            self.assertNotEqual(done.returncode, 0)
            self.assertIn("uncertainty_study.py --parts novel", done.stderr)


if __name__ == "__main__":
    unittest.main()
