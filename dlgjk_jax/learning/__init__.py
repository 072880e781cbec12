"""The learned first level (paper section 4): grids and reduced coordinates, datasets,
DLNet, the threshold K and its certified margin, model files, sampled models, the
two-level checker and the real-time guard."""
