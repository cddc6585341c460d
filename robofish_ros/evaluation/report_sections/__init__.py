"""REPORT.md's sections, a module each (evaluation/report_text.render puts them together)."""
