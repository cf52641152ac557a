"""Result tables shared by every command and report."""
