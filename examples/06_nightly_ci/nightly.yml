# Example 6: the cosim night on GitHub Actions. Copy to .github/workflows/nightly.yml.
#
# Every night (and on demand) it installs the project from its own pyproject.toml, flies every
# scenario in scenarios/ against the baseline committed in baselines/default/ (`cosim nightly`),
# and publishes what the night wrote: the JUnit file as a test report, summary.md as the job
# summary, and the night folder (index.html, summary.json, junit.xml, summary.md, each run's
# folder) as an artifact. `cosim nightly` exits 1 when a scenario fails or regresses and 2 on bad
# input: its step then fails, the publishing steps still run (`!cancelled()`), and the job fails.
name: cosim nightly

on:
  schedule:
    - cron: "17 2 * * *"          # 02:17 UTC every night
  workflow_dispatch: {}

permissions:
  contents: read
  checks: write                   # the JUnit report is published as a check run

jobs:
  nightly:
    runs-on: ubuntu-latest
    timeout-minutes: 60           # a night of the shipped scenarios takes minutes on 2 cores
    env:
      NIGHT_DIR: reports/nightly/ci
      JUNIT_FILE: reports/junit/cosim-nightly.xml
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip

      - name: Install cosim
        run: python -m pip install -e .

      # The history (trend plots, "what changed since the last night") lives in
      # reports/history.sqlite, not in the repository: carry it from night to night.
      - name: Restore the night history
        uses: actions/cache@v4
        with:
          path: reports/history.sqlite
          key: cosim-history-${{ github.run_id }}
          restore-keys: cosim-history-

      - name: Fly the night
        run: python -m cosim nightly --out "$NIGHT_DIR" --junit "$JUNIT_FILE"

      - name: Job summary
        if: ${{ !cancelled() && hashFiles('reports/nightly/ci/summary.md') != '' }}
        run: cat "$NIGHT_DIR/summary.md" >> "$GITHUB_STEP_SUMMARY"

      - name: Publish the JUnit report
        if: ${{ !cancelled() && hashFiles('reports/junit/cosim-nightly.xml') != '' }}
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: reports/junit/cosim-nightly.xml
          check_name: cosim nightly

      - name: Upload the night (index.html, junit.xml, summary.md, runs)
        if: ${{ !cancelled() }}
        uses: actions/upload-artifact@v4
        with:
          name: cosim-night-${{ github.run_id }}
          path: |
            reports/nightly/ci/index.html
            reports/nightly/ci/summary.json
            reports/nightly/ci/summary.md
            reports/nightly/ci/junit.xml
            reports/nightly/ci/runs/
            reports/junit/cosim-nightly.xml
          if-no-files-found: warn
          retention-days: 30
