"""The autoencoder: encoders, regularizers, training, its optimizer and its batches."""
