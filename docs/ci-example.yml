# Example CI job (GitHub Actions): regress coverage and accuracy of your own scenarios on the twin.
# `raptar-twin check` exits 0 when every [expect] band holds, 4 when any is violated, 2 on bad
# input and 3 on a robot/instrument fault; --junit writes a report CI systems display natively.
name: raptar-twin regression
on: [push, pull_request]
jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install (the README's command)
        run: python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]"
      - name: Check the scenarios' bands (and drift from the accepted baseline)
        run: |
          . .venv/bin/activate
          raptar-twin check scenarios/*.toml --baseline baseline/ --junit report.xml --workers 2
      - name: Publish the report
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: report.xml
# Accept the current runs as the new baseline (commit baseline/ afterwards):
#   raptar-twin check scenarios/*.toml --baseline baseline/ --accept
# Propose bands for a new scenario (paste the printed lines under [expect]):
#   raptar-twin check scenarios/my_cell.toml --suggest --seeds 5
