"""The compiled closed loop, batch flights and the FlightLog."""
