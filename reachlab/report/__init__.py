"""A study's report, apart from the science that computes it (``reachlab.study``): its tables
as CSV, one self-contained HTML page with its figures (Plotly, inlined, drawn as SVG) and
tables, styled like the dashboard and laid out for A4 print, and the folder
``reachlab study --report`` writes."""

from reachlab.report.html import html_report
from reachlab.report.tables import csv_tables, write_report

__all__ = ["csv_tables", "html_report", "write_report"]
