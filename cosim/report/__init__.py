"""Reports: the run report (run_report.py, figures.py) and the nightly/campaign pages. The only
package that imports matplotlib (Agg backend)."""
