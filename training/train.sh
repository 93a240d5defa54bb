#!/usr/bin/env bash
# Reproduces the learned reconstruction's training from scratch on CPU: a virtual environment with
# PyTorch and scikit-image (training/requirements.txt), the sample images, the simulated data, the
# training (resumable: run it again after an interruption) and the export of the weights the library
# embeds. Extra arguments go to train.py (e.g. --steps N to replay a recorded schedule).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv-train
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r training/requirements.txt
exec nice -n 19 "$VENV/bin/python" training/train.py all --work target/learned-training "$@"
