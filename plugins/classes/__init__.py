"""The classes kinid's built-in plugins register lazily: imported when first used (with torch)."""
