# Runs the README's commands: the tests (with the smoke workflow, which writes the report)
# and uploads its report folder, results/smoke/report/, as an artifact.
#
# What runs and what skips where (`-rs` in the summary names every skip and its reason):
#   - here (GitHub's ubuntu-latest: not root, sudo without a password): .ci/setup installs
#     Slurm and munge with `sudo -n apt-get`, and .ci/run runs tests/test_slurm.py through
#     `sudo -n` (slurmd runs jobs as root); the browser tests (tests/test_report_browser.py,
#     tests/test_monte_carlo_browser.py) use the runner's Google Chrome; npm comes from
#     setup-node, so tests/test_foxglove_compat.py runs. Nothing is expected to skip.
#   - a machine as root with apt-get (Debian 12, as the README's measurements): the same,
#     with Debian's chromium.
#   - not root and no password-less sudo: tests/test_slurm.py skips (needs root), and the
#     browser tests skip unless a chromium, chromium-browser or google-chrome is installed;
#     without npm, tests/test_foxglove_compat.py skips.
name: ci
on:
  push:
  pull_request:
jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: actions/setup-node@v4
        with:
          node-version: "20"
      - name: Tests and the smoke workflow (.ci/run)
        run: bash .ci/run
      - name: Upload the report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: report
          path: results/smoke/report/
          if-no-files-found: warn
