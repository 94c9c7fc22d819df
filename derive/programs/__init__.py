"""The filters, written once as programs that derive/translate/ prints as C99 and Python."""
