"""The shipped surrogate networks (manifest.json + safetensors); data only, no code."""
