"""AccelCal device layer: transports, frame parsers, simulator, recording (no Qt)."""
