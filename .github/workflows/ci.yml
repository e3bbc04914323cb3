# Runs the README's commands: the tests (with the smoke workflow, which writes the report)
# and uploads its report folder, results/smoke/report/, as an artifact.
name: ci
on:
  push:
  pull_request:
jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 90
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
