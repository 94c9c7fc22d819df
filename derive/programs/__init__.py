"""The filters, written once as programs that derive/program.py prints as C99 and Python."""
