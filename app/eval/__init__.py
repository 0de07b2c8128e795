"""The experiment runner: the dissertation's scenario matrix -> results, tables and plots.

`python -m app eval` (app/eval_cli.py) drives it. Pure parts, tested without MuJoCo: the matrix
(`matrix`), where anomalies go (`placement`), the metrics (`metrics`) and the tables (`tables`).
The rest runs the scenarios (`execute`, `backends`, `runner`) and draws them (`plots`).
"""
