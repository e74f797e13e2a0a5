"""Recording file formats: readers and writers."""
