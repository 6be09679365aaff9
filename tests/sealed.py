"""The seal on every HDF5 file lockstep writes (io/hdf5.h): its first 512
bytes, HDF5's user block, hold the XXH3-128 and length of the rest, checked
before libhdf5 reads the file. A test that edits a file through h5py, to reach
a check behind the seal (a dataset's own digest, a run's identity), reseals it
as lockstep would; without that the edit is refused at the seal."""
import xxhash

SEAL_BYTES = 512


def reseal(path):
    with open(path, "r+b") as f:
        f.seek(SEAL_BYTES)
        rest = f.read()
        text = (f"lockstep HDF5 file\nxxh3_128 {xxhash.xxh3_128_hexdigest(rest)}\n"
                f"bytes {len(rest)}\n").encode()
        f.seek(0)
        f.write(text.ljust(SEAL_BYTES, b"\0"))
