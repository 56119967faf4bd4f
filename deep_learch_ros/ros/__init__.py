"""What the nodes share: message conversions, QoS profiles, parameters, diagnostics, spinning."""
