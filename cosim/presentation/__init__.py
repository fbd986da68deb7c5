"""What users look at: terminal tables, the HTML report, figures."""
