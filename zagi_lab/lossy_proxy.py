"""A UDP proxy on loopback that drops a share of the datagrams each way (seeded): the lossy link
of tests/test_reliability.py and scripts/mission_loss.py."""

import random
import socket
import threading


class LossyProxy:
    """Listens on a free loopback port; what a client sends there goes to ``target`` and the
    answers come back, each datagram dropped with probability ``loss``."""

    def __init__(self, target, loss: float, seed: int = 0):
        self.target = target
        self.loss = loss
        self.rng = random.Random(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        for s in (self.front, self.back):
            s.settimeout(0.05)
        self.address = self.front.getsockname()
        self.client = None
        self.dropped = self.passed = 0
        self._stop = False
        self._threads = [threading.Thread(target=self._pump, args=(self.front, True), daemon=True),
                         threading.Thread(target=self._pump, args=(self.back, False), daemon=True)]
        for t in self._threads:
            t.start()

    def _pump(self, sock, outbound):
        while not self._stop:
            try:
                data, addr = sock.recvfrom(65535)
            except (socket.timeout, OSError):
                continue
            if outbound:
                self.client = addr
            if self.rng.random() < self.loss:
                self.dropped += 1
                continue
            self.passed += 1
            try:
                if outbound:
                    self.back.sendto(data, self.target)
                elif self.client is not None:
                    self.front.sendto(data, self.client)
            except OSError:
                pass

    def close(self):
        self._stop = True
        for t in self._threads:
            t.join(1)
        self.front.close()
        self.back.close()
